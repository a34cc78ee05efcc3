// The binding's step solvers for the glue's calculate (ruckig_solvers.cpp).
#pragma once

#include <string>

namespace batbot {

// Find Ruckig's 24 compiled solver functions in the ruckig binding at binding_path (already loaded by Python); ""
// when all are found, else what is missing. Before it succeeds, the glue's calculate must not run.
std::string bind_ruckig_solvers(const char* binding_path);

}  // namespace batbot
