# Tag-based filtering.
string[] tags                  # empty: no tag filter

uint8 FILTER_MODE_ANY = 0      # any tag matches
uint8 FILTER_MODE_ALL = 1      # all tags must match

uint8 filter_mode
