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

// The 24 symbols, in the order of the definitions below (ruckig 0.19.4, the pinned version).
constexpr const char* SYMBOLS[] = {
    "_ZN6ruckig12BrakeProfile29get_position_brake_trajectoryEddddddd",
    "_ZN6ruckig12BrakeProfile29get_velocity_brake_trajectoryEdddd",
    "_ZN6ruckig12BrakeProfile42get_second_order_position_brake_trajectoryEddddd",
    "_ZN6ruckig12BrakeProfile42get_second_order_velocity_brake_trajectoryEv",
    "_ZN6ruckig23PositionFirstOrderStep111get_profileERKNS_7ProfileERNS_5BlockE",
    "_ZN6ruckig23PositionFirstOrderStep1C1Edddd",
    "_ZN6ruckig23PositionFirstOrderStep211get_profileERNS_7ProfileE",
    "_ZN6ruckig23PositionFirstOrderStep2C1Eddddd",
    "_ZN6ruckig23PositionThirdOrderStep111get_profileERKNS_7ProfileERNS_5BlockE",
    "_ZN6ruckig23PositionThirdOrderStep1C1Eddddddddddd",
    "_ZN6ruckig23PositionThirdOrderStep211get_profileERNS_7ProfileE",
    "_ZN6ruckig23PositionThirdOrderStep2C1Edddddddddddd",
    "_ZN6ruckig23VelocityThirdOrderStep111get_profileERKNS_7ProfileERNS_5BlockE",
    "_ZN6ruckig23VelocityThirdOrderStep1C1Eddddddd",
    "_ZN6ruckig23VelocityThirdOrderStep211get_profileERNS_7ProfileE",
    "_ZN6ruckig23VelocityThirdOrderStep2C1Edddddddd",
    "_ZN6ruckig24PositionSecondOrderStep111get_profileERKNS_7ProfileERNS_5BlockE",
    "_ZN6ruckig24PositionSecondOrderStep1C1Edddddddd",
    "_ZN6ruckig24PositionSecondOrderStep211get_profileERNS_7ProfileE",
    "_ZN6ruckig24PositionSecondOrderStep2C1Eddddddddd",
    "_ZN6ruckig24VelocitySecondOrderStep111get_profileERKNS_7ProfileERNS_5BlockE",
    "_ZN6ruckig24VelocitySecondOrderStep1C1Edddd",
    "_ZN6ruckig24VelocitySecondOrderStep211get_profileERNS_7ProfileE",
    "_ZN6ruckig24VelocitySecondOrderStep2C1Eddddd",
};
constexpr int COUNT = sizeof(SYMBOLS) / sizeof(SYMBOLS[0]);

void* solvers[COUNT] = {};  // the binding's addresses, bound once (bind_ruckig_solvers)

// The binding's function i, called with the arguments as the ABI passes them.
template <class R, class... A>
R forward(int i, A... a) {
    return reinterpret_cast<R (*)(A...)>(solvers[i])(a...);
}

using D = double;
using P = void*;
using C = const void*;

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

// The definitions under the headers' symbols (the order of SYMBOLS). Constructors: (object, arguments) -> void;
// step 1's get_profile: (object, const Profile&, Block&) -> bool; step 2's: (object, Profile&) -> bool.
void brake_position(P s, D a, D b, D c, D d, D e, D f, D g) __asm__(
    "_ZN6ruckig12BrakeProfile29get_position_brake_trajectoryEddddddd");
void brake_position(P s, D a, D b, D c, D d, D e, D f, D g) { forward<void>(0, s, a, b, c, d, e, f, g); }
void brake_velocity(P s, D a, D b, D c, D d) __asm__("_ZN6ruckig12BrakeProfile29get_velocity_brake_trajectoryEdddd");
void brake_velocity(P s, D a, D b, D c, D d) { forward<void>(1, s, a, b, c, d); }
void brake_position2(P s, D a, D b, D c, D d, D e) __asm__(
    "_ZN6ruckig12BrakeProfile42get_second_order_position_brake_trajectoryEddddd");
void brake_position2(P s, D a, D b, D c, D d, D e) { forward<void>(2, s, a, b, c, d, e); }
void brake_velocity2(P s) __asm__("_ZN6ruckig12BrakeProfile42get_second_order_velocity_brake_trajectoryEv");
void brake_velocity2(P s) { forward<void>(3, s); }

bool position1_step1(P s, C in, P block) __asm__(
    "_ZN6ruckig23PositionFirstOrderStep111get_profileERKNS_7ProfileERNS_5BlockE");
bool position1_step1(P s, C in, P block) { return forward<bool>(4, s, in, block); }
void position1_step1_new(P s, D a, D b, D c, D d) __asm__("_ZN6ruckig23PositionFirstOrderStep1C1Edddd");
void position1_step1_new(P s, D a, D b, D c, D d) { forward<void>(5, s, a, b, c, d); }
bool position1_step2(P s, P profile) __asm__("_ZN6ruckig23PositionFirstOrderStep211get_profileERNS_7ProfileE");
bool position1_step2(P s, P profile) { return forward<bool>(6, s, profile); }
void position1_step2_new(P s, D a, D b, D c, D d, D e) __asm__("_ZN6ruckig23PositionFirstOrderStep2C1Eddddd");
void position1_step2_new(P s, D a, D b, D c, D d, D e) { forward<void>(7, s, a, b, c, d, e); }

bool position3_step1(P s, C in, P block) __asm__(
    "_ZN6ruckig23PositionThirdOrderStep111get_profileERKNS_7ProfileERNS_5BlockE");
bool position3_step1(P s, C in, P block) { return forward<bool>(8, s, in, block); }
void position3_step1_new(P s, D a, D b, D c, D d, D e, D f, D g, D h, D i, D j, D k) __asm__(
    "_ZN6ruckig23PositionThirdOrderStep1C1Eddddddddddd");
void position3_step1_new(P s, D a, D b, D c, D d, D e, D f, D g, D h, D i, D j, D k) {
    forward<void>(9, s, a, b, c, d, e, f, g, h, i, j, k);
}
bool position3_step2(P s, P profile) __asm__("_ZN6ruckig23PositionThirdOrderStep211get_profileERNS_7ProfileE");
bool position3_step2(P s, P profile) { return forward<bool>(10, s, profile); }
void position3_step2_new(P s, D a, D b, D c, D d, D e, D f, D g, D h, D i, D j, D k, D l) __asm__(
    "_ZN6ruckig23PositionThirdOrderStep2C1Edddddddddddd");
void position3_step2_new(P s, D a, D b, D c, D d, D e, D f, D g, D h, D i, D j, D k, D l) {
    forward<void>(11, s, a, b, c, d, e, f, g, h, i, j, k, l);
}

bool velocity3_step1(P s, C in, P block) __asm__(
    "_ZN6ruckig23VelocityThirdOrderStep111get_profileERKNS_7ProfileERNS_5BlockE");
bool velocity3_step1(P s, C in, P block) { return forward<bool>(12, s, in, block); }
void velocity3_step1_new(P s, D a, D b, D c, D d, D e, D f, D g) __asm__(
    "_ZN6ruckig23VelocityThirdOrderStep1C1Eddddddd");
void velocity3_step1_new(P s, D a, D b, D c, D d, D e, D f, D g) { forward<void>(13, s, a, b, c, d, e, f, g); }
bool velocity3_step2(P s, P profile) __asm__("_ZN6ruckig23VelocityThirdOrderStep211get_profileERNS_7ProfileE");
bool velocity3_step2(P s, P profile) { return forward<bool>(14, s, profile); }
void velocity3_step2_new(P s, D a, D b, D c, D d, D e, D f, D g, D h) __asm__(
    "_ZN6ruckig23VelocityThirdOrderStep2C1Edddddddd");
void velocity3_step2_new(P s, D a, D b, D c, D d, D e, D f, D g, D h) { forward<void>(15, s, a, b, c, d, e, f, g, h); }

bool position2_step1(P s, C in, P block) __asm__(
    "_ZN6ruckig24PositionSecondOrderStep111get_profileERKNS_7ProfileERNS_5BlockE");
bool position2_step1(P s, C in, P block) { return forward<bool>(16, s, in, block); }
void position2_step1_new(P s, D a, D b, D c, D d, D e, D f, D g, D h) __asm__(
    "_ZN6ruckig24PositionSecondOrderStep1C1Edddddddd");
void position2_step1_new(P s, D a, D b, D c, D d, D e, D f, D g, D h) { forward<void>(17, s, a, b, c, d, e, f, g, h); }
bool position2_step2(P s, P profile) __asm__("_ZN6ruckig24PositionSecondOrderStep211get_profileERNS_7ProfileE");
bool position2_step2(P s, P profile) { return forward<bool>(18, s, profile); }
void position2_step2_new(P s, D a, D b, D c, D d, D e, D f, D g, D h, D i) __asm__(
    "_ZN6ruckig24PositionSecondOrderStep2C1Eddddddddd");
void position2_step2_new(P s, D a, D b, D c, D d, D e, D f, D g, D h, D i) {
    forward<void>(19, s, a, b, c, d, e, f, g, h, i);
}

bool velocity2_step1(P s, C in, P block) __asm__(
    "_ZN6ruckig24VelocitySecondOrderStep111get_profileERKNS_7ProfileERNS_5BlockE");
bool velocity2_step1(P s, C in, P block) { return forward<bool>(20, s, in, block); }
void velocity2_step1_new(P s, D a, D b, D c, D d) __asm__("_ZN6ruckig24VelocitySecondOrderStep1C1Edddd");
void velocity2_step1_new(P s, D a, D b, D c, D d) { forward<void>(21, s, a, b, c, d); }
bool velocity2_step2(P s, P profile) __asm__("_ZN6ruckig24VelocitySecondOrderStep211get_profileERNS_7ProfileE");
bool velocity2_step2(P s, P profile) { return forward<bool>(22, s, profile); }
void velocity2_step2_new(P s, D a, D b, D c, D d, D e) __asm__("_ZN6ruckig24VelocitySecondOrderStep2C1Eddddd");
void velocity2_step2_new(P s, D a, D b, D c, D d, D e) { forward<void>(23, s, a, b, c, d, e); }
