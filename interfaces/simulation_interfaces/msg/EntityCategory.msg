# An entity's major category; finer distinctions go in tags.
uint8 CATEGORY_OBJECT         = 0    # generic or unspecified
uint8 CATEGORY_ROBOT          = 1    # mobile robots, arms, drones, ...
uint8 CATEGORY_HUMAN          = 2
uint8 CATEGORY_DYNAMIC_OBJECT = 4    # vehicles, animals, mobile obstacles
uint8 CATEGORY_STATIC_OBJECT  = 5    # does not move unless set by SetEntityState

uint8 category
