// Times Pinocchio's crba, computeGeneralizedGravity, nonLinearEffects, aba
// and rnea (and crba, aba in the WORLD convention) on a model read from the text file that export_model.py writes
// (format in its docstring), built with Model::addJoint and
// Model::appendBodyToJoint: Pinocchio's C++ URDF parser is not used.
//
//   bench MODEL.txt [--states N] [--reps R] [--seed S]
//
// Prints one JSON object on stdout: the values at the file's check state
// (for export_model.py --check) and, per algorithm, the min and median over
// R repetitions of the mean ns per call over one pass through N random
// states (drawn once, in the file's ranges; v in [-2, 2], a in [-5, 5],
// tau in [-10, 10]). Not part of the project's build: run.sh builds it.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "pinocchio/multibody.hpp"
#include "pinocchio/algorithm/aba.hpp"
#include "pinocchio/algorithm/crba.hpp"
#include "pinocchio/algorithm/rnea.hpp"

// The build's name (-DBENCH_VARIANT=lib), for the JSON.
#ifndef BENCH_VARIANT
#define BENCH_VARIANT unnamed
#endif
#define BENCH_STR2(x) #x
#define BENCH_STR(x) BENCH_STR2(x)

using namespace pinocchio;
using Eigen::VectorXd;
// The argument type of the instantiations in the wheel's
// libpinocchio_default.so: calls with plain VectorXd arguments would
// instantiate crba and aba (not rnea) in this file instead.
using CRef = Eigen::Ref<const VectorXd>;

namespace {

struct JointSpec {
    std::string name;
    std::string type;
    long parent = 0;
    Eigen::Vector3d axis;
    Eigen::Matrix3d rot;
    Eigen::Vector3d trans;
    double mass = 0;
    Eigen::Vector3d com;
    Eigen::Matrix3d inertia;
    double lo = 0, hi = 0;
};

struct Spec {
    std::string name;
    Eigen::Vector3d gravity;
    std::vector<JointSpec> joints;
    std::vector<double> check_q, check_v, check_a, check_tau;
};

[[noreturn]] void fail(const std::string &msg) {
    std::fprintf(stderr, "bench: error: %s\n", msg.c_str());
    std::exit(2);
}

double num(std::istringstream &in, const std::string &what) {
    std::string tok;
    if (!(in >> tok)) fail("missing number: " + what);
    char *end = nullptr;
    double x = std::strtod(tok.c_str(), &end);
    if (*end != '\0' || !std::isfinite(x)) fail("bad number '" + tok + "': " + what);
    return x;
}

std::vector<double> nums(std::istringstream &in, const std::string &what) {
    std::vector<double> out;
    std::string tok;
    while (in >> tok) {
        char *end = nullptr;
        double x = std::strtod(tok.c_str(), &end);
        if (*end != '\0' || !std::isfinite(x)) fail("bad number '" + tok + "': " + what);
        out.push_back(x);
    }
    return out;
}

Spec read_spec(const std::string &path) {
    std::ifstream f(path);
    if (!f) fail("cannot open " + path);
    Spec s;
    std::string line;
    if (!std::getline(f, line) || line != "npd-pinocchio-model 1")
        fail(path + ": not an npd-pinocchio-model 1 file");
    long njoints = -1;
    while (std::getline(f, line)) {
        std::istringstream in(line);
        std::string key;
        if (!(in >> key) || key[0] == '#') continue;
        if (key == "name") {
            in >> s.name;
        } else if (key == "gravity") {
            for (int i = 0; i < 3; ++i) s.gravity[i] = num(in, "gravity");
        } else if (key == "njoints") {
            njoints = std::lround(num(in, "njoints"));
        } else if (key == "joint") {
            JointSpec j;
            in >> j.name >> j.type;
            j.parent = std::lround(num(in, "parent"));
            for (int i = 0; i < 3; ++i) j.axis[i] = num(in, "axis");
            for (int r = 0; r < 3; ++r)
                for (int c = 0; c < 3; ++c) j.rot(r, c) = num(in, "rotation");
            for (int i = 0; i < 3; ++i) j.trans[i] = num(in, "translation");
            j.mass = num(in, "mass");
            for (int i = 0; i < 3; ++i) j.com[i] = num(in, "com");
            double ixx = num(in, "I"), ixy = num(in, "I"), ixz = num(in, "I");
            double iyy = num(in, "I"), iyz = num(in, "I"), izz = num(in, "I");
            j.inertia << ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz;
            j.lo = num(in, "lo");
            j.hi = num(in, "hi");
            if (j.parent < 0 || j.parent > long(s.joints.size()))
                fail("joint " + j.name + ": parent out of range");
            s.joints.push_back(j);
        } else if (key == "check_q") {
            s.check_q = nums(in, key);
        } else if (key == "check_v") {
            s.check_v = nums(in, key);
        } else if (key == "check_a") {
            s.check_a = nums(in, key);
        } else if (key == "check_tau") {
            s.check_tau = nums(in, key);
        } else {
            fail(path + ": unknown record " + key);
        }
    }
    size_t n = s.joints.size();
    if (njoints != long(n) || n == 0) fail(path + ": njoints does not match the joint lines");
    if (s.check_q.size() != n || s.check_v.size() != n || s.check_a.size() != n ||
        s.check_tau.size() != n)
        fail(path + ": check state is not one number per joint");
    return s;
}

JointModel joint_model(const JointSpec &j) {
    const std::string &t = j.type;
    if (t == "RX") return JointModelRX();
    if (t == "RY") return JointModelRY();
    if (t == "RZ") return JointModelRZ();
    if (t == "RU") return JointModelRevoluteUnaligned(j.axis);
    if (t == "RUBX") return JointModelRUBX();
    if (t == "RUBY") return JointModelRUBY();
    if (t == "RUBZ") return JointModelRUBZ();
    if (t == "RUBU") return JointModelRevoluteUnboundedUnaligned(j.axis);
    if (t == "PX") return JointModelPX();
    if (t == "PY") return JointModelPY();
    if (t == "PZ") return JointModelPZ();
    if (t == "PU") return JointModelPrismaticUnaligned(j.axis);
    fail("joint " + j.name + ": unknown type " + t);
}

Model build(const Spec &s) {
    Model model;
    model.name = s.name;
    for (const JointSpec &j : s.joints) {
        SE3 placement(j.rot, j.trans);
        JointIndex id = model.addJoint(JointIndex(j.parent), joint_model(j), placement, j.name);
        model.appendBodyToJoint(id, Inertia(j.mass, j.com, Symmetric3(j.inertia)), SE3::Identity());
    }
    model.gravity = Motion(s.gravity, Eigen::Vector3d::Zero());
    if (size_t(model.nv) != s.joints.size()) fail("model nv != number of joints");
    return model;
}

// Pinocchio's configuration (nq) from one coordinate per joint.
VectorXd to_config(const Model &model, const std::vector<double> &x) {
    VectorXd q(model.nq);
    for (JointIndex j = 1; j < JointIndex(model.njoints); ++j) {
        int iq = model.idx_qs[j], iv = model.idx_vs[j];
        if (model.nqs[j] == 2) {
            q[iq] = std::cos(x[iv]);
            q[iq + 1] = std::sin(x[iv]);
        } else {
            q[iq] = x[iv];
        }
    }
    return q;
}

VectorXd to_vec(const std::vector<double> &x) {
    return Eigen::Map<const VectorXd>(x.data(), Eigen::Index(x.size()));
}

void put_vec(const char *key, const VectorXd &x, bool comma = true) {
    std::printf("\"%s\": [", key);
    for (Eigen::Index i = 0; i < x.size(); ++i) std::printf("%s%.17g", i ? ", " : "", x[i]);
    std::printf("]%s", comma ? ", " : "");
}

void put_mat(const char *key, const Eigen::MatrixXd &m) {
    std::printf("\"%s\": [", key);
    for (Eigen::Index r = 0; r < m.rows(); ++r) {
        std::printf("%s[", r ? ", " : "");
        for (Eigen::Index c = 0; c < m.cols(); ++c) std::printf("%s%.17g", c ? ", " : "", m(r, c));
        std::printf("]");
    }
    std::printf("], ");
}

}  // namespace

int main(int argc, char **argv) {
    std::string path;
    long nstates = 1000, reps = 201;
    unsigned long seed = 1;
    for (int i = 1; i < argc; ++i) {
        std::string a = argv[i];
        auto next = [&](const char *what) -> long {
            if (i + 1 >= argc) fail(std::string(what) + " needs a value");
            char *end = nullptr;
            long v = std::strtol(argv[++i], &end, 10);
            if (*end != '\0' || v < 1) fail(std::string(what) + ": expected a positive integer");
            return v;
        };
        if (a == "--states") nstates = next("--states");
        else if (a == "--reps") reps = next("--reps");
        else if (a == "--seed") seed = (unsigned long)next("--seed");
        else if (!a.empty() && a[0] == '-') fail("unknown option " + a);
        else if (path.empty()) path = a;
        else fail("more than one model file");
    }
    if (path.empty()) fail("usage: bench MODEL.txt [--states N] [--reps R] [--seed S]");

    Spec spec = read_spec(path);
    Model model = build(spec);
    Data data(model);
    const int nv = model.nv;

    // Values at the check state.
    VectorXd q0 = to_config(model, spec.check_q);
    VectorXd v0 = to_vec(spec.check_v), a0 = to_vec(spec.check_a), t0 = to_vec(spec.check_tau);
    Eigen::MatrixXd M = crba(model, data, CRef(q0));
    M.triangularView<Eigen::StrictlyLower>() = M.transpose().triangularView<Eigen::StrictlyLower>();
    VectorXd g = computeGeneralizedGravity(model, data, CRef(q0));
    VectorXd c = nonLinearEffects(model, data, CRef(q0), CRef(v0)) - g;
    VectorXd ddq = aba(model, data, CRef(q0), CRef(v0), CRef(t0));
    // The same in Pinocchio's WORLD convention (timed too: it is the faster
    // one in Pinocchio 3 and later; the default, as in Python, is LOCAL).
    Eigen::MatrixXd Mw = crba(model, data, CRef(q0), Convention::WORLD);
    Mw.triangularView<Eigen::StrictlyLower>() = Mw.transpose().triangularView<Eigen::StrictlyLower>();
    VectorXd ddqw = aba(model, data, CRef(q0), CRef(v0), CRef(t0), Convention::WORLD);
    VectorXd tau = rnea(model, data, CRef(q0), CRef(v0), CRef(a0));

    // Random states.
    std::mt19937_64 rng(seed);
    std::vector<VectorXd> qs, vs, as, ts;
    for (long k = 0; k < nstates; ++k) {
        std::vector<double> x(nv);
        for (int i = 0; i < nv; ++i)
            x[i] = std::uniform_real_distribution<double>(spec.joints[i].lo, spec.joints[i].hi)(rng);
        qs.push_back(to_config(model, x));
        VectorXd v(nv), a(nv), t(nv);
        for (int i = 0; i < nv; ++i) v[i] = std::uniform_real_distribution<double>(-2, 2)(rng);
        for (int i = 0; i < nv; ++i) a[i] = std::uniform_real_distribution<double>(-5, 5)(rng);
        for (int i = 0; i < nv; ++i) t[i] = std::uniform_real_distribution<double>(-10, 10)(rng);
        vs.push_back(v);
        as.push_back(a);
        ts.push_back(t);
    }

    volatile double sink = 0;
    const char *names[] = {"crba", "gravity", "nle", "aba", "rnea", "crba_world", "aba_world"};
    const int nalgo = 7;
    std::vector<std::vector<double>> ns(nalgo);
    using clock = std::chrono::steady_clock;
    // Mean ns per call over one pass through the states (the call is inlined
    // into the loop: no indirect call in the timing).
    auto pass = [&](auto &&call) {
        double acc = 0;
        auto t_start = clock::now();
        for (long k = 0; k < nstates; ++k) acc += call(k);
        auto t_end = clock::now();
        sink = sink + acc;
        return std::chrono::duration<double, std::nano>(t_end - t_start).count() / double(nstates);
    };
    auto run = [&](int i) {
        switch (i) {
        case 0: return pass([&](long k) { return crba(model, data, CRef(qs[k]))(0, 0); });
        case 1: return pass([&](long k) { return computeGeneralizedGravity(model, data, CRef(qs[k]))[0]; });
        case 2: return pass([&](long k) { return nonLinearEffects(model, data, CRef(qs[k]), CRef(vs[k]))[0]; });
        case 3: return pass([&](long k) { return aba(model, data, CRef(qs[k]), CRef(vs[k]), CRef(ts[k]))[0]; });
        case 4: return pass([&](long k) { return rnea(model, data, CRef(qs[k]), CRef(vs[k]), CRef(as[k]))[0]; });
        case 5: return pass([&](long k) { return crba(model, data, CRef(qs[k]), Convention::WORLD)(0, 0); });
        default: return pass([&](long k) { return aba(model, data, CRef(qs[k]), CRef(vs[k]), CRef(ts[k]), Convention::WORLD)[0]; });
        }
    };
    // One warm-up pass each, then the repetitions, the algorithms taking
    // turns so that drift and noise fall on all of them alike.
    for (int i = 0; i < nalgo; ++i) run(i);
    for (long r = 0; r < reps; ++r)
        for (int i = 0; i < nalgo; ++i) ns[i].push_back(run(i));

    std::printf("{\"name\": \"%s\", \"variant\": \"%s\", \"nv\": %d, \"states\": %ld, \"reps\": %ld, ",
                spec.name.c_str(), BENCH_STR(BENCH_VARIANT), nv, nstates, reps);
    std::printf("\"check\": {");
    put_vec("q", to_vec(spec.check_q));
    put_vec("v", v0);
    put_vec("a", a0);
    put_vec("tau", t0);
    put_mat("M", M);
    put_vec("g", g);
    put_vec("c", c);
    put_vec("aba", ddq);
    put_vec("rnea", tau);
    put_mat("M_world", Mw);
    put_vec("aba_world", ddqw, false);
    std::printf("}, \"ns_per_call\": {");
    for (int i = 0; i < nalgo; ++i) {
        std::vector<double> &x = ns[i];
        std::sort(x.begin(), x.end());
        size_t n = x.size();
        double median = n % 2 ? x[n / 2] : 0.5 * (x[n / 2 - 1] + x[n / 2]);
        std::printf("%s\"%s\": {\"min\": %.2f, \"median\": %.2f}", i ? ", " : "", names[i], x.front(),
                    median);
    }
    std::printf("}, \"sink\": %.6g}\n", double(sink));
    return 0;
}
