# An entity's type and description.
EntityCategory category
string description             # optional, human-readable
string[] tags                  # optional
