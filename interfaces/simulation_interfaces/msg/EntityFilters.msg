# Filters of entity queries (GetEntities, GetEntitiesStates); all given filters apply together.
string filter                  # POSIX extended regular expression on names; empty: all
EntityCategory[] categories    # any of these; empty: no category filter (feature ENTITY_CATEGORIES)
TagsFilter tags                # feature ENTITY_TAGS
Bounds bounds                  # entities overlapping these; other than TYPE_EMPTY needs ENTITY_BOUNDS_* features
