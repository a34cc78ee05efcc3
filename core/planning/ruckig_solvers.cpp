// Ruckig's compiled step solvers for the glue's own calculate (ruckig_glue.cpp), taken from the ruckig binding.
//
// Ruckig's calculate is header code (calculator_target.hpp) around 24 functions compiled in Ruckig's sources: the
// step-1 and step-2 profile solvers and the brake profiles. The ruckig wheel ships the headers but not those sources;
// its binding exports the 24 functions (their default-visibility symbols). The glue's calculate calls them through
// the definitions below, each under the symbol the headers' calls refer to (an assembler label), each forwarding to the
// binding's own machine code, found by name (dlsym) in the binding already loaded. So the solvers' arithmetic is the
// binding's own, and only the synchronisation around it is compiled here (tests/test_trajectory.py holds the plans to
// the binding's calculate bit for bit). This file includes no Ruckig header: its definitions are plain functions of
// the ABI (the object first, references as pointers); the symbols stay inside the extension (hidden visibility).
#include <dlfcn.h>

#include <string>

#include "ruckig_solvers.hpp"

namespace {

using D = double;
using P = void*;
using C = const void*;

// The 24 functions (ruckig 0.19.4, the pinned version), one line each: (return type, local name, the symbol the
// headers' calls refer to, the ABI's parameters: the object first, references as pointers, then the arguments passed
// on). Constructors: (object, arguments) -> void; step 1's get_profile: (object, const Profile&, Block&) -> bool;
// step 2's: (object, Profile&) -> bool. Each line gives the binding's address table its slot, dlsym its name and the
// definition below its label, so that no name or slot is written twice.
#define RUCKIG_SOLVERS(X)                                                                                              \
    X(void, brake_position, "_ZN6ruckig12BrakeProfile29get_position_brake_trajectoryEddddddd",                        \
      (P s, D a, D b, D c, D d, D e, D f, D g), s, a, b, c, d, e, f, g)                                               \
    X(void, brake_velocity, "_ZN6ruckig12BrakeProfile29get_velocity_brake_trajectoryEdddd", (P s, D a, D b, D c, D d), \
      s, a, b, c, d)                                                                                                   \
    X(void, brake_position2, "_ZN6ruckig12BrakeProfile42get_second_order_position_brake_trajectoryEddddd",            \
      (P s, D a, D b, D c, D d, D e), s, a, b, c, d, e)                                                               \
    X(void, brake_velocity2, "_ZN6ruckig12BrakeProfile42get_second_order_velocity_brake_trajectoryEv", (P s), s)       \
    X(bool, position1_step1, "_ZN6ruckig23PositionFirstOrderStep111get_profileERKNS_7ProfileERNS_5BlockE",            \
      (P s, C in, P block), s, in, block)                                                                              \
    X(void, position1_step1_new, "_ZN6ruckig23PositionFirstOrderStep1C1Edddd", (P s, D a, D b, D c, D d), s, a, b, c, \
      d)                                                                                                               \
    X(bool, position1_step2, "_ZN6ruckig23PositionFirstOrderStep211get_profileERNS_7ProfileE", (P s, P profile), s,   \
      profile)                                                                                                         \
    X(void, position1_step2_new, "_ZN6ruckig23PositionFirstOrderStep2C1Eddddd", (P s, D a, D b, D c, D d, D e), s, a, \
      b, c, d, e)                                                                                                      \
    X(bool, position3_step1, "_ZN6ruckig23PositionThirdOrderStep111get_profileERKNS_7ProfileERNS_5BlockE",            \
      (P s, C in, P block), s, in, block)                                                                              \
    X(void, position3_step1_new, "_ZN6ruckig23PositionThirdOrderStep1C1Eddddddddddd",                                 \
      (P s, D a, D b, D c, D d, D e, D f, D g, D h, D i, D j, D k), s, a, b, c, d, e, f, g, h, i, j, k)               \
    X(bool, position3_step2, "_ZN6ruckig23PositionThirdOrderStep211get_profileERNS_7ProfileE", (P s, P profile), s,   \
      profile)                                                                                                         \
    X(void, position3_step2_new, "_ZN6ruckig23PositionThirdOrderStep2C1Edddddddddddd",                                \
      (P s, D a, D b, D c, D d, D e, D f, D g, D h, D i, D j, D k, D l), s, a, b, c, d, e, f, g, h, i, j, k, l)       \
    X(bool, velocity3_step1, "_ZN6ruckig23VelocityThirdOrderStep111get_profileERKNS_7ProfileERNS_5BlockE",            \
      (P s, C in, P block), s, in, block)                                                                              \
    X(void, velocity3_step1_new, "_ZN6ruckig23VelocityThirdOrderStep1C1Eddddddd",                                     \
      (P s, D a, D b, D c, D d, D e, D f, D g), s, a, b, c, d, e, f, g)                                               \
    X(bool, velocity3_step2, "_ZN6ruckig23VelocityThirdOrderStep211get_profileERNS_7ProfileE", (P s, P profile), s,   \
      profile)                                                                                                         \
    X(void, velocity3_step2_new, "_ZN6ruckig23VelocityThirdOrderStep2C1Edddddddd",                                    \
      (P s, D a, D b, D c, D d, D e, D f, D g, D h), s, a, b, c, d, e, f, g, h)                                       \
    X(bool, position2_step1, "_ZN6ruckig24PositionSecondOrderStep111get_profileERKNS_7ProfileERNS_5BlockE",           \
      (P s, C in, P block), s, in, block)                                                                              \
    X(void, position2_step1_new, "_ZN6ruckig24PositionSecondOrderStep1C1Edddddddd",                                   \
      (P s, D a, D b, D c, D d, D e, D f, D g, D h), s, a, b, c, d, e, f, g, h)                                       \
    X(bool, position2_step2, "_ZN6ruckig24PositionSecondOrderStep211get_profileERNS_7ProfileE", (P s, P profile), s,  \
      profile)                                                                                                         \
    X(void, position2_step2_new, "_ZN6ruckig24PositionSecondOrderStep2C1Eddddddddd",                                  \
      (P s, D a, D b, D c, D d, D e, D f, D g, D h, D i), s, a, b, c, d, e, f, g, h, i)                               \
    X(bool, velocity2_step1, "_ZN6ruckig24VelocitySecondOrderStep111get_profileERKNS_7ProfileERNS_5BlockE",           \
      (P s, C in, P block), s, in, block)                                                                              \
    X(void, velocity2_step1_new, "_ZN6ruckig24VelocitySecondOrderStep1C1Edddd", (P s, D a, D b, D c, D d), s, a, b, c,\
      d)                                                                                                               \
    X(bool, velocity2_step2, "_ZN6ruckig24VelocitySecondOrderStep211get_profileERNS_7ProfileE", (P s, P profile), s,  \
      profile)                                                                                                         \
    X(void, velocity2_step2_new, "_ZN6ruckig24VelocitySecondOrderStep2C1Eddddd", (P s, D a, D b, D c, D d, D e), s,   \
      a, b, c, d, e)

#define RUCKIG_SLOT(ret, name, symbol, params, ...) name##_slot,
enum Slot { RUCKIG_SOLVERS(RUCKIG_SLOT) COUNT };
#undef RUCKIG_SLOT

#define RUCKIG_SYMBOL(ret, name, symbol, params, ...) symbol,
constexpr const char* SYMBOLS[COUNT] = {RUCKIG_SOLVERS(RUCKIG_SYMBOL)};
#undef RUCKIG_SYMBOL

void* solvers[COUNT] = {};  // the binding's addresses, bound once (bind_ruckig_solvers)

// The binding's function in `slot`, called with the arguments as the ABI passes them.
template <class R, class... A>
R forward(Slot slot, A... a) {
    return reinterpret_cast<R (*)(A...)>(solvers[slot])(a...);
}

}  // namespace

namespace batbot {

std::string bind_ruckig_solvers(const char* binding_path) {
    void* binding = dlopen(binding_path, RTLD_NOW | RTLD_NOLOAD);  // the binding Python loaded (not a second copy)
    if (binding == nullptr) return std::string("the ruckig binding is not loaded: ") + binding_path;
    for (int i = 0; i < COUNT; ++i) {
        solvers[i] = dlsym(binding, SYMBOLS[i]);
        if (solvers[i] == nullptr) {
            dlclose(binding);
            return std::string("the ruckig binding exports no ") + SYMBOLS[i];
        }
    }
    dlclose(binding);  // (NOLOAD took a reference: the binding stays loaded by Python)
    return "";
}

}  // namespace batbot

// The definitions under the headers' symbols (an assembler label each), forwarding to the binding's own.
#define RUCKIG_DEFINE(ret, name, symbol, params, ...)                                                                 \
    ret name params __asm__(symbol);                                                                                   \
    ret name params { return forward<ret>(name##_slot, __VA_ARGS__); }
RUCKIG_SOLVERS(RUCKIG_DEFINE)
#undef RUCKIG_DEFINE
