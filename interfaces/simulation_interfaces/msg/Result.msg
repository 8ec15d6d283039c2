# The outcome of a simulation_interfaces call; a service may add its own codes above 100.
uint8 RESULT_FEATURE_UNSUPPORTED = 0   # see GetSimulatorFeatures
uint8 RESULT_OK = 1
uint8 RESULT_NOT_FOUND = 2
uint8 RESULT_INCORRECT_STATE = 3       # e.g. a call while another change is under way (busy)
uint8 RESULT_OPERATION_FAILED = 4      # error_message says why

uint8 result
string error_message
