// The dynamics check's common case in C++ (dynamics_check.DynamicsChecker.check_many): every sample's torque by
// Pinocchio's own rnea (header-only, from the libpinocchio wheel's headers, pinned in pyproject.toml to the pin the
// rest of batbot uses) and its usage of the limits, in one call per check instead of one binding call per sample and
// a compiled kernel after them.
//
// Only the parts of the model RNEA reads are rebuilt here (joint kinds, parents, placements, body inertias, armature,
// gravity), each number copied as it is: tests/test_robot_model.py holds Rnea.torques to pin.rnea bit for bit, and
// tests/test_kernels.py SampleCheck.check's usage rows to the numpy lines they replaced.
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>

namespace nb = nanobind;
namespace pin = pinocchio;

using Rows = nb::ndarray<const double, nb::numpy, nb::ndim<2>>;  // any strides: the planner passes column blocks
using OutRows = nb::ndarray<double, nb::numpy, nb::ndim<2>>;
using Stack = nb::ndarray<const double, nb::numpy, nb::shape<-1, 3, 3>, nb::c_contig>;   // one 3x3 per joint
using Poses = nb::ndarray<const double, nb::numpy, nb::shape<-1, 4, 4>, nb::c_contig>;   // one 4x4 per joint
using Points = nb::ndarray<const double, nb::numpy, nb::shape<-1, 3>, nb::c_contig>;     // one 3-vector per joint
using Point = nb::ndarray<const double, nb::numpy, nb::shape<3>, nb::c_contig>;
using Vector = nb::ndarray<const double, nb::numpy, nb::ndim<1>, nb::c_contig>;
using OutVector = nb::ndarray<double, nb::numpy, nb::ndim<1>, nb::c_contig>;

namespace {

pin::JointModel joint_of_kind(const std::string& kind) {
    if (kind == "JointModelRX") return pin::JointModelRX();
    if (kind == "JointModelRY") return pin::JointModelRY();
    if (kind == "JointModelRZ") return pin::JointModelRZ();
    throw std::invalid_argument("the C++ RNEA supports revolute joints about x, y or z (JointModelRX/RY/RZ), not "
                                + kind);
}

// A (k, n) block of doubles anywhere in memory: element (i, j) at base[i * row + j * col] (strides in elements).
struct Block {
    double* base;
    int64_t row, col;
    double& operator()(size_t i, size_t j) const { return base[static_cast<int64_t>(i) * row + static_cast<int64_t>(j) * col]; }
};

template <typename Array>
Block block_of(const Array& a) {
    return Block{const_cast<double*>(a.data()), static_cast<int64_t>(a.stride(0)), static_cast<int64_t>(a.stride(1))};
}

class Rnea {
  public:
    // kinds[i], parents[i], placements[i] (4x4 homogeneous), masses[i], levers[i] (3), rotational inertias[i] (3x3,
    // about the centre of mass) of joint i + 1 (joint 0, the universe, is implicit); armature (nv), gravity (3).
    Rnea(const std::vector<std::string>& kinds, const std::vector<int>& parents, Poses placements, Vector masses,
         Points levers, Stack inertias, Vector armature, Point gravity) {
        const size_t n = kinds.size();
        if (parents.size() != n || placements.shape(0) != n || masses.shape(0) != n || levers.shape(0) != n
            || inertias.shape(0) != n) {
            throw std::invalid_argument("the C++ RNEA needs one kind, parent, placement, mass, lever and inertia "
                                        "per joint");
        }
        auto P = placements.view(), I = inertias.view();
        auto L = levers.view();
        for (size_t i = 0; i < n; ++i) {
            Eigen::Matrix3d rotation;
            Eigen::Vector3d translation, lever;
            Eigen::Matrix3d inertia;
            for (int r = 0; r < 3; ++r) {
                translation[r] = P(i, r, 3);
                lever[r] = L(i, r);
                for (int c = 0; c < 3; ++c) {
                    rotation(r, c) = P(i, r, c);
                    inertia(r, c) = I(i, r, c);
                }
            }
            const auto id = model_.addJoint(parents[i], joint_of_kind(kinds[i]), pin::SE3(rotation, translation),
                                            "joint" + std::to_string(i + 1));
            // set, not appended: appending to the joint's zero inertia would recompute the lever as m c / m
            model_.inertias[id] = pin::Inertia(masses.data()[i], lever, inertia);
        }
        if (armature.shape(0) != static_cast<size_t>(model_.nv)) {
            throw std::invalid_argument("the C++ RNEA needs one armature per velocity");
        }
        for (Eigen::Index j = 0; j < model_.nv; ++j) model_.armature[j] = armature.data()[j];
        model_.gravity.linear(Eigen::Vector3d(gravity.data()[0], gravity.data()[1], gravity.data()[2]));
        data_ = pin::Data(model_);
        q_.resize(model_.nq);
        v_.resize(model_.nv);
        a_.resize(model_.nv);
    }

    // tau[i] = rnea(q[i], qd[i], qdd[i]) for every row i (N m), into tau (k, nv).
    void torques_of(Rows q, Rows qd, Rows qdd, OutRows tau) {
        const size_t k = q.shape(0), nv = static_cast<size_t>(model_.nv);
        if (q.shape(1) != nv || qd.shape(1) != nv || qdd.shape(1) != nv || tau.shape(1) != nv || qd.shape(0) != k
            || qdd.shape(0) != k || tau.shape(0) != k) {
            throw std::invalid_argument("the C++ RNEA needs q, qd, qdd and tau of the same (samples, nv) shape");
        }
        torques(block_of(q), block_of(qd), block_of(qdd), block_of(tau), k);
    }

    // The same on blocks of k rows of nv (shapes checked by the caller).
    void torques(const Block& q, const Block& qd, const Block& qdd, const Block& tau, size_t k) {
        const Eigen::Index nv = model_.nv;
        for (size_t i = 0; i < k; ++i) {
            for (Eigen::Index j = 0; j < nv; ++j) {
                q_[j] = q(i, j);
                v_[j] = qd(i, j);
                a_[j] = qdd(i, j);
            }
            const Eigen::VectorXd& t = pin::rnea(model_, data_, q_, v_, a_);
            for (Eigen::Index j = 0; j < nv; ++j) tau(i, j) = t[j];
        }
    }

    Eigen::Index nv() const { return model_.nv; }

  private:
    pin::Model model_;
    pin::Data data_;
    Eigen::VectorXd q_, v_, a_;  // one sample's q, qd, qdd (allocated once)
};

// Python's max and min of two floats (numba's too, which the kernel this replaces used): the first unless the
// second compares greater (less), so a NaN second argument is never taken.
double py_max(double a, double b) { return b > a ? b : a; }
double py_min(double a, double b) { return b < a ? b : a; }

std::vector<double> copied(const Vector& v, size_t n, const char* what) {
    if (v.shape(0) != n) throw std::invalid_argument(std::string("the check needs ") + std::to_string(n) + " " + what);
    return std::vector<double>(v.data(), v.data() + n);
}

// The limits' usage of a check's samples, with their torques by an Rnea; the running peaks live in the two arrays
// given at construction (the Python checker's, which it resets and reads).
class SampleCheck {
  public:
    // scale (2 nv): 1 / omega_max then 1 / tau_max; j23_weights (2 nv): the J2/J3 motor share's weights on a usage
    // row; q_min, q_max (nv) rad; fraction: the usage allowed; v_step (nv) rad/s the command may step at;
    // peak_rows (2 nv + 1) and min_margin (nv): the running peaks, updated in place by a recorded check.
    SampleCheck(const Rnea& rnea, Vector scale, Vector j23_weights, Vector q_min, Vector q_max, double fraction,
                Vector v_step, OutVector peak_rows, OutVector min_margin)
        : rnea_(rnea), nv_(static_cast<size_t>(rnea.nv())), scale_(copied(scale, 2 * nv_, "scales")),
          weights_(copied(j23_weights, 2 * nv_, "J2/J3 weights")), q_min_(copied(q_min, nv_, "lower stops")),
          q_max_(copied(q_max, nv_, "upper stops")), v_step_(copied(v_step, nv_, "step speeds")), fraction_(fraction),
          peak_rows_(peak_rows), min_margin_(min_margin) {
        if (peak_rows.shape(0) != 2 * nv_ + 1 || min_margin.shape(0) != nv_) {
            throw std::invalid_argument("the check's peaks need 2 nv + 1 usages and nv margins");
        }
    }

    // For samples (k, nv) q, qd, qdd: the torques into tau[:k] (N m), the usage rows into rows[:k] (|qd| / omega_max,
    // |tau| / tau_max, the J2/J3 motor share), the margins to the nearest stop into margin[:k] (rad); with `record`,
    // the running peaks. True when nothing breaks a limit: every usage <= fraction, every margin >= 0, and the first
    // sample's step from q_prev within v_step * dt (pass q_prev = q[0] for no step check).
    bool check_arrays(Rows q, Rows qd, Rows qdd, Vector q_prev, double dt, bool record, OutRows tau, OutRows rows,
                      OutRows margin) {
        const size_t k = q.shape(0), nv = nv_;
        if (q.shape(1) != nv || qd.shape(1) != nv || qdd.shape(1) != nv || qd.shape(0) != k || qdd.shape(0) != k) {
            throw std::invalid_argument("the check needs q, qd and qdd of the same (samples, nv) shape");
        }
        if (tau.shape(0) < k || rows.shape(0) < k || margin.shape(0) < k || tau.shape(1) != nv
            || rows.shape(1) != 2 * nv + 1 || margin.shape(1) != nv || q_prev.shape(0) != nv) {
            throw std::invalid_argument("the check's buffers need room for every sample: (k, nv), (k, 2 nv + 1), "
                                        "(k, nv), and q_prev (nv)");
        }
        return check(block_of(q), block_of(qd), block_of(qdd), k, q_prev.data(), dt, record, block_of(tau),
                     block_of(rows), block_of(margin));
    }

    // The same on blocks (shapes checked by the caller).
    bool check(const Block& Q, const Block& V, const Block& A, size_t k, const double* q_prev, double dt, bool record,
               const Block& T, const Block& U, const Block& M) {
        const size_t nv = nv_, width = 2 * nv + 1;
        rnea_.torques(Q, V, A, T, k);
        double* peaks = peak_rows_.data();
        double* least = min_margin_.data();
        bool fine = true;
        for (size_t i = 0; i < k; ++i) {
            for (size_t j = 0; j < nv; ++j) {
                U(i, j) = std::abs(V(i, j)) * scale_[j];
                U(i, nv + j) = std::abs(T(i, j)) * scale_[nv + j];
            }
            double share = 0.0;
            for (size_t j = 0; j < 2 * nv; ++j) share += U(i, j) * weights_[j];  // rounded product, then the sum
            U(i, 2 * nv) = share;
            for (size_t j = 0; j < nv; ++j) {
                M(i, j) = py_min(Q(i, j) - q_min_[j], q_max_[j] - Q(i, j));
                fine = fine && M(i, j) >= 0.0;
            }
            for (size_t j = 0; j < width; ++j) {
                fine = fine && U(i, j) <= fraction_;
                if (record) peaks[j] = py_max(peaks[j], U(i, j));
            }
            if (record) {
                for (size_t j = 0; j < nv; ++j) least[j] = py_min(least[j], M(i, j));
            }
        }
        if (k > 0) {
            for (size_t j = 0; j < nv; ++j) fine = fine && std::abs(Q(0, j) - q_prev[j]) <= v_step_[j] * dt;
        }
        return fine;
    }

    size_t nv() const { return nv_; }

  private:
    Rnea rnea_;
    size_t nv_;
    std::vector<double> scale_, weights_, q_min_, q_max_, v_step_;
    double fraction_;
    OutVector peak_rows_, min_margin_;  // held: the Python checker's arrays
};

}  // namespace

// The check for compiled callers (numba: planning/kernels.py declares it by the name it registers the address
// under): the SampleCheck at address `check` on the samples q, qd, qdd = columns q_col, qd_col, qdd_col onwards of
// k rows of `values` (row_stride doubles a row), into tau, rows and margin (C-contiguous, (k or more, nv),
// (.., 2 nv + 1), (.., nv)). Returns CHECK_FINE when nothing breaks a limit, CHECK_BROKEN when something does, and
// CHECK_FAILED if the C++ threw (no exception crosses into the caller's frames); the caller owns the shapes
// (kernels.command_and_check checks them).
constexpr int64_t CHECK_FINE = 1, CHECK_BROKEN = 0, CHECK_FAILED = -1;

extern "C" int64_t batbot_sample_check(uintptr_t check, double* values, int64_t k, int64_t row_stride, int64_t q_col,
                                       int64_t qd_col, int64_t qdd_col, const double* q_prev, double dt,
                                       int64_t record, double* tau, double* rows, double* margin) noexcept {
    try {
        auto* self = reinterpret_cast<SampleCheck*>(check);
        const int64_t nv = static_cast<int64_t>(self->nv());
        const Block Q{values + q_col, row_stride, 1}, V{values + qd_col, row_stride, 1},
            A{values + qdd_col, row_stride, 1};
        return self->check(Q, V, A, static_cast<size_t>(k), q_prev, dt, record != 0, Block{tau, nv, 1},
                           Block{rows, 2 * nv + 1, 1}, Block{margin, nv, 1})
                   ? CHECK_FINE
                   : CHECK_BROKEN;
    } catch (...) {
        return CHECK_FAILED;
    }
}

NB_MODULE(_dynamics_glue, m) {
    nb::class_<Rnea>(m, "Rnea")
        .def(nb::init<const std::vector<std::string>&, const std::vector<int>&, Poses, Vector, Points, Stack, Vector,
                      Point>(),
             nb::arg("kinds"), nb::arg("parents"), nb::arg("placements"), nb::arg("masses"), nb::arg("levers"),
             nb::arg("inertias"), nb::arg("armature"), nb::arg("gravity"))
        .def("torques", &Rnea::torques_of, nb::arg("q"), nb::arg("qd"), nb::arg("qdd"), nb::arg("tau"));
    nb::class_<SampleCheck>(m, "SampleCheck")
        .def(nb::init<const Rnea&, Vector, Vector, Vector, Vector, double, Vector, OutVector, OutVector>(),
             nb::arg("rnea"), nb::arg("scale"), nb::arg("j23_weights"), nb::arg("q_min"), nb::arg("q_max"),
             nb::arg("fraction"), nb::arg("v_step"), nb::arg("peak_rows"), nb::arg("min_margin"))
        .def("check", &SampleCheck::check_arrays, nb::arg("q"), nb::arg("qd"), nb::arg("qdd"), nb::arg("q_prev"),
             nb::arg("dt"), nb::arg("record"), nb::arg("tau"), nb::arg("rows"), nb::arg("margin"))
        // its address, for batbot_sample_check (the Python object keeps it alive: its owner holds both)
        .def_prop_ro("address", [](const SampleCheck& c) { return reinterpret_cast<uintptr_t>(&c); });
    // batbot_sample_check's address, for a compiled caller to register (numba: llvmlite's add_symbol)
    m.def("sample_check_entry", []() { return reinterpret_cast<uintptr_t>(&batbot_sample_check); });
    m.attr("CHECK_FINE") = CHECK_FINE;
    m.attr("CHECK_BROKEN") = CHECK_BROKEN;
    m.attr("CHECK_FAILED") = CHECK_FAILED;
}
