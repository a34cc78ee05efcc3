// The Ruckig re-plan's per-tick glue in C++, on the ruckig Python binding's own objects.
//
// The ruckig wheel's binding is built with nanobind; an extension built with the nanobind of the same internals ABI
// (pinned in pyproject.toml's build requirements) shares its type registry, so a ruckig.Trajectory or
// ruckig.InputParameter passed in from Python arrives here as the binding's C++ object itself. Only ruckig's
// header-only parts are compiled here (Trajectory::at_time, the InputParameter's vectors, and the target calculator of
// Ruckig's calculate, whose compiled step solvers are the binding's own: ruckig_solvers.cpp). Every float is the one
// the Python path computes (tests/test_trajectory.py holds side_by_side to the binding's at_time, replan_input, through
// JerkLimitedPlanner.replan_from, to plan_lists on Ruckig's state lists, and Calculator to the binding's calculate,
// bit for bit).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>
#include <ruckig/calculator_target.hpp>
#include <ruckig/input_parameter.hpp>
#include <ruckig/trajectory.hpp>

#include "ruckig_solvers.hpp"

namespace nb = nanobind;

using Trajectory = ruckig::Trajectory<ruckig::DynamicDOFs>;
using Input = ruckig::InputParameter<ruckig::DynamicDOFs>;
using Times = nb::ndarray<const double, nb::numpy, nb::ndim<1>, nb::c_contig>;
using States = nb::ndarray<double, nb::numpy, nb::ndim<3>, nb::c_contig>;

namespace {

// The input statuses of replan_input (exported as module attributes: jerk_limited.py compares with INPUT_OK).
constexpr int INPUT_OK = 0;
constexpr int INPUT_CHECK_IN_PYTHON = 1;  // not the common case: the Python checks name what is wrong

// Relative closeness (of vb to -v0, ab to a0, qb to q0) under which a joint counts as a constant-acceleration arc;
// exported, and the one value jerk_limited._check_not_mirror_arc tests with too.
constexpr double MIRROR_RTOL = 1e-13;

double clamped(double t, double end) { return std::min(std::max(t, 0.0), end); }

// The common case of jerk_limited.JerkLimitedPlanner._fine and _check_not_mirror_arc: every input finite, the
// target inside the velocity and acceleration bounds, and no joint on the arc ruckig 0.19 crashes on.
bool common_case(const Input& in) {
    for (size_t j = 0; j < in.degrees_of_freedom; ++j) {
        const double q0 = in.current_position[j], v0 = in.current_velocity[j], a0 = in.current_acceleration[j];
        const double qb = in.target_position[j], vb = in.target_velocity[j], ab = in.target_acceleration[j];
        if (!(std::isfinite(q0) && std::isfinite(v0) && std::isfinite(a0) && std::isfinite(qb) && std::isfinite(vb)
              && std::isfinite(ab))) {
            return false;
        }
        if (!(std::abs(vb) <= in.max_velocity[j] && std::abs(ab) <= in.max_acceleration[j])) {
            return false;
        }
        if (std::abs(qb - q0) <= MIRROR_RTOL * std::max(std::abs(q0), 1.0)
            && std::abs(ab - a0) <= MIRROR_RTOL * std::abs(a0) && std::abs(vb + v0) <= MIRROR_RTOL * std::abs(v0)
            && a0 * v0 < 0.0) {
            return false;
        }
    }
    return true;
}

// Segment a's and b's (q, qd, qdd) side by side at the k times t (s) into out (k, 3, n_a + n_b, C order); b starts
// at b_start s; each segment's time clamped to its [0, duration] (jerk_limited.JerkLimited.side_by_side).
void evaluate_side_by_side(const Trajectory& a, const Trajectory& b, double b_start, const double* t, size_t k,
                           double* out) {
    const size_t na = a.degrees_of_freedom, nb_ = b.degrees_of_freedom, n = na + nb_;
    std::vector<double> qa(na), va(na), aa(na), qb(nb_), vb(nb_), ab(nb_);
    double* row = out;
    for (size_t i = 0; i < k; ++i, row += 3 * n) {
        a.at_time(clamped(t[i], a.get_duration()), qa, va, aa);
        b.at_time(clamped(t[i] - b_start, b.get_duration()), qb, vb, ab);
        std::copy(qa.begin(), qa.end(), row);
        std::copy(qb.begin(), qb.end(), row + na);
        std::copy(va.begin(), va.end(), row + n);
        std::copy(vb.begin(), vb.end(), row + n + na);
        std::copy(aa.begin(), aa.end(), row + 2 * n);
        std::copy(ab.begin(), ab.end(), row + 2 * n + na);
    }
}

void side_by_side(const Trajectory& a, const Trajectory& b, double b_start, Times times, States out) {
    const size_t n = a.degrees_of_freedom + b.degrees_of_freedom, k = times.shape(0);
    if (out.shape(0) != k || out.shape(1) != 3 || out.shape(2) != n) {
        throw nb::value_error("side_by_side: out must have the shape (len(times), 3, n_a + n_b)");
    }
    evaluate_side_by_side(a, b, b_start, times.data(), k, out.data());
}

// A re-plan's input, in place: the current state from `from` at time t (s, clamped to its [0, duration]), each entry
// + 0.0 (-0.0 -> 0.0, as the Python path adds it), the target (qb, vb, ab) and the minimum duration (s). Returns
// INPUT_OK, or INPUT_CHECK_IN_PYTHON when the inputs are not the common case (the input is filled all the same).
// (The targets are in.degrees_of_freedom doubles each, from the trajectory's joints; the input's vectors keep their
// storage: nothing is allocated, as the compiled re-plan runs this every tick.)
int fill_replan_input(Input& in, const Trajectory& from, double t, const double* qb, const double* vb, const double* ab,
                      double min_duration) {
    const size_t n = in.degrees_of_freedom;
    from.at_time(clamped(t, from.get_duration()), in.current_position, in.current_velocity, in.current_acceleration);
    for (size_t j = 0; j < n; ++j) {
        in.current_position[j] += 0.0;
        in.current_velocity[j] += 0.0;
        in.current_acceleration[j] += 0.0;
    }
    in.target_position.assign(qb, qb + n);
    in.target_velocity.assign(vb, vb + n);
    in.target_acceleration.assign(ab, ab + n);
    in.minimum_duration = min_duration;
    return common_case(in) ? INPUT_OK : INPUT_CHECK_IN_PYTHON;
}

// fill_replan_input from Python (JerkLimitedPlanner.replan_from), its joints checked.
int replan_input(Input& in, const Trajectory& from, double t, const std::vector<double>& qb,
                 const std::vector<double>& vb, const std::vector<double>& ab, double min_duration) {
    const size_t n = in.degrees_of_freedom;
    if (from.degrees_of_freedom != n || qb.size() != n || vb.size() != n || ab.size() != n) {
        throw nb::value_error("replan_input: the trajectory, the targets and the input must have the same joints");
    }
    return fill_replan_input(in, from, t, qb.data(), vb.data(), ab.data(), min_duration);
}

// Ruckig's calculate of a state-to-state trajectory, as the binding's Ruckig(n).calculate(input, trajectory) runs it
// for an input without intermediate waypoints (its validation, then its target calculator; delta_time -1, as the
// binding's Ruckig(n) has it), with the binding's own step solvers. Not thread-safe (the calculator's scratch).
class Calculator {
  public:
    explicit Calculator(size_t dofs) : dofs_(dofs), target_(dofs) {}

    // Ruckig's Result (an int), or throws ruckig::RuckigError as the binding's calculate does.
    int calculate(const Input& in, Trajectory& traj) {
        if (in.degrees_of_freedom != dofs_ || traj.degrees_of_freedom != dofs_) {
            throw nb::value_error("Calculator.calculate: the input and the trajectory must have its joints");
        }
        in.validate<true>(false, true);  // (throws on an invalid input, as the binding's calculate)
        bool interrupted = false;
        return static_cast<int>(target_.calculate<true>(in, traj, -1.0, interrupted));
    }

  private:
    size_t dofs_;
    ruckig::TargetCalculator<ruckig::DynamicDOFs> target_;
};

bool planned(int result) {
    return result == static_cast<int>(ruckig::Result::Working) || result == static_cast<int>(ruckig::Result::Finished);
}

}  // namespace

// The 1 kHz re-plan for compiled callers (numba: kernels.jerk_limited_replan_tick): replan_input into the input at
// address `input` from the trajectory at `from` at time t (s) to the targets qb, vb, ab (n doubles each: rad, rad/s,
// rad/s^2) in >= min_duration s, then, in the common case, the Calculator at `calculator`'s plan into the trajectory
// at `out`, whose duration and independent minimum durations (s) go into durations (n + 1). Returns REPLAN_OK; or
// REPLAN_IN_PYTHON, with `out` not a plan, when the input is not the common case or Ruckig did not plan (the Python
// path then takes the tick, with its checks and messages); no exception crosses into the caller's frames.
constexpr int64_t REPLAN_OK = 0, REPLAN_IN_PYTHON = 1;

extern "C" int64_t batbot_ruckig_replan(uintptr_t calculator, uintptr_t input, uintptr_t from, double t,
                                        const double* qb, const double* vb, const double* ab, double min_duration,
                                        uintptr_t out, double* durations) noexcept {
    try {
        auto& calc = *reinterpret_cast<Calculator*>(calculator);
        auto& in = *reinterpret_cast<Input*>(input);
        auto& traj = *reinterpret_cast<Trajectory*>(out);
        const auto& start = *reinterpret_cast<const Trajectory*>(from);
        const size_t n = in.degrees_of_freedom;
        if (start.degrees_of_freedom != n || traj.degrees_of_freedom != n) return REPLAN_IN_PYTHON;
        if (fill_replan_input(in, start, t, qb, vb, ab, min_duration) != INPUT_OK) return REPLAN_IN_PYTHON;
        if (!planned(calc.calculate(in, traj))) return REPLAN_IN_PYTHON;
        durations[0] = traj.get_duration();
        const auto& independent = traj.get_independent_min_durations();
        for (size_t j = 0; j < n; ++j) durations[1 + j] = independent[j];
        return REPLAN_OK;
    } catch (...) {
        return REPLAN_IN_PYTHON;
    }
}

// side_by_side for compiled callers (numba: planning/kernels.py declares it by the name it registers the address
// under), on the trajectories at addresses a and b (trajectory_address), into out (k, 3, n_a + n_b, C order), which
// has room for `capacity` doubles. Returns SIDE_BY_SIDE_OK, or SIDE_BY_SIDE_FAILED with out untouched when it has too
// little room or the C++ threw (no exception crosses into the caller's frames).
constexpr int64_t SIDE_BY_SIDE_OK = 0, SIDE_BY_SIDE_FAILED = -1;

extern "C" int64_t batbot_side_by_side(uintptr_t a, uintptr_t b, double b_start, const double* times, int64_t k,
                                       double* out, int64_t capacity) noexcept {
    try {
        const auto& ta = *reinterpret_cast<const Trajectory*>(a);
        const auto& tb = *reinterpret_cast<const Trajectory*>(b);
        const auto width = static_cast<int64_t>(3 * (ta.degrees_of_freedom + tb.degrees_of_freedom));
        if (k < 0 || k * width > capacity) return SIDE_BY_SIDE_FAILED;
        evaluate_side_by_side(ta, tb, b_start, times, static_cast<size_t>(k), out);
        return SIDE_BY_SIDE_OK;
    } catch (...) {
        return SIDE_BY_SIDE_FAILED;
    }
}

NB_MODULE(_ruckig_glue, m) {
    m.doc() = "The Ruckig re-plan's per-tick glue on the ruckig binding's own objects (see ruckig_glue.cpp).";
    // the binding's step solvers for Calculator, from the binding Python has loaded: the version built against only
    // (the solvers fill objects laid out by its headers)
    nb::module_ ruckig_module = nb::module_::import_("ruckig");
    const std::string version = nb::cast<std::string>(ruckig_module.attr("__version__"));
    if (version != BATBOT_RUCKIG_VERSION) {
        throw nb::import_error(("batbot's Ruckig glue was built against ruckig " BATBOT_RUCKIG_VERSION ", not "
                                + version + ": reinstall batbot (make install)").c_str());
    }
    const std::string path = nb::cast<std::string>(ruckig_module.attr("__file__"));
    if (const std::string missing = batbot::bind_ruckig_solvers(path.c_str()); !missing.empty()) {
        throw nb::import_error(("batbot's Ruckig glue cannot use the ruckig binding: " + missing).c_str());
    }
    nb::class_<Calculator>(m, "Calculator")
        .def(nb::init<size_t>(), nb::arg("dofs"))
        .def("calculate", &Calculator::calculate, nb::arg("input"), nb::arg("trajectory"))
        .def_prop_ro("address", [](const Calculator& c) { return reinterpret_cast<uintptr_t>(&c); });
    m.def("input_address", [](const Input& in) { return reinterpret_cast<uintptr_t>(&in); }, nb::arg("input"));
    m.def("replan_entry", []() { return reinterpret_cast<uintptr_t>(&batbot_ruckig_replan); });
    m.attr("REPLAN_OK") = REPLAN_OK;
    m.attr("INPUT_OK") = INPUT_OK;
    m.attr("INPUT_CHECK_IN_PYTHON") = INPUT_CHECK_IN_PYTHON;
    m.attr("MIRROR_RTOL") = MIRROR_RTOL;
    m.def("side_by_side", &side_by_side, nb::arg("a"), nb::arg("b"), nb::arg("b_start"), nb::arg("times"),
          nb::arg("out"));
    // the C++ object of a ruckig.Trajectory, for batbot_side_by_side (whoever passes it keeps the Python object)
    m.def("trajectory_address", [](const Trajectory& t) { return reinterpret_cast<uintptr_t>(&t); },
          nb::arg("trajectory"));
    m.def("side_by_side_entry", []() { return reinterpret_cast<uintptr_t>(&batbot_side_by_side); });
    m.attr("SIDE_BY_SIDE_OK") = SIDE_BY_SIDE_OK;
    m.def("replan_input", &replan_input, nb::arg("input"), nb::arg("from_trajectory"), nb::arg("t"), nb::arg("qb"),
          nb::arg("vb"), nb::arg("ab"), nb::arg("min_duration"));
}
