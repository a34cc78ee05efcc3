// nanobind's runtime (its nb_combined.cpp) for the dynamics glue, as a source of its own: setuptools names an object
// after its source's path, so the two extensions, built side by side, would otherwise both compile the one
// nb_combined.cpp into the same object, each with its own flags.
#include <nb_combined.cpp>
