"""The exported library's real-time rules, each measured (docs/deploy.md).

* no heap allocation and no lock inside ``adaptrack_step`` after ``adaptrack_create``: a C++
  harness replaces ``malloc`` / ``calloc`` / ``realloc`` / ``free`` / the aligned allocators and
  ``pthread_mutex_lock`` (symbol interposition: the library's and libstdc++'s calls land there
  too) and counts them over 10⁵ steps on the states of a real Panda run; the same harness on a
  build with an allocation put into the step on purpose counts 10⁵ (the counter can fail);
* no system call inside the loop: the harness under ``strace -f`` between two marker writes;
* bad input: every error status, with the documented safe torque (zero, or the last good one)
  and the estimates left as they were; the effort clamp, the torque-rate limiter, the first-call
  flag.
"""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest
from deploy_helpers import compiler_or_skip, export_to, prepared, states_file

HARNESS = r"""
// Counts heap allocations and mutex locks made by adaptrack_step over N calls.
#include <dlfcn.h>
#include <pthread.h>
#include <unistd.h>
#include <cstdio>
#include <cstdlib>
#include <vector>
#include "adaptrack_controller.h"

extern "C" void *__libc_malloc(size_t);
extern "C" void *__libc_calloc(size_t, size_t);
extern "C" void *__libc_realloc(void *, size_t);
extern "C" void __libc_free(void *);
extern "C" void *__libc_memalign(size_t, size_t);

static volatile int counting = 0;
static long allocations = 0, releases = 0, locks = 0;

extern "C" void *malloc(size_t n) { if (counting) ++allocations; return __libc_malloc(n); }
extern "C" void *calloc(size_t a, size_t b) { if (counting) ++allocations; return __libc_calloc(a, b); }
extern "C" void *realloc(void *p, size_t n) { if (counting) ++allocations; return __libc_realloc(p, n); }
extern "C" void free(void *p) { if (counting && p) ++releases; __libc_free(p); }
extern "C" void *memalign(size_t a, size_t n) { if (counting) ++allocations; return __libc_memalign(a, n); }
extern "C" void *aligned_alloc(size_t a, size_t n) { if (counting) ++allocations; return __libc_memalign(a, n); }
extern "C" int posix_memalign(void **p, size_t a, size_t n) {
  if (counting) ++allocations;
  *p = __libc_memalign(a, n);
  return *p ? 0 : 12;
}
typedef int (*lock_fn)(pthread_mutex_t *);
static lock_fn real_lock = nullptr;
extern "C" int pthread_mutex_lock(pthread_mutex_t *m) {
  if (counting) ++locks;
  if (!real_lock) real_lock = (lock_fn)dlsym(RTLD_NEXT, "pthread_mutex_lock");
  return real_lock(m);
}

int main(int argc, char **argv) {
  // argv: data file, controller, states file (rows x 2 nv doubles), calls
  char error[512];
  adaptrack_controller *c = adaptrack_create(argv[1], argv[2], error, sizeof error);
  if (!c) { std::fprintf(stderr, "%s\n", error); return 2; }
  const int nv = adaptrack_nv(c);
  std::vector<double> states;
  FILE *f = std::fopen(argv[3], "rb");
  double v;
  while (std::fread(&v, sizeof v, 1, f) == 1) states.push_back(v);
  std::fclose(f);
  const long rows = (long)states.size() / (2 * nv), calls = std::atol(argv[4]);
  const double period = adaptrack_period(c);
  std::vector<double> tau(nv);
  long errors = 0;
  pthread_mutex_t probe = PTHREAD_MUTEX_INITIALIZER;
  pthread_mutex_lock(&probe);  // resolve the real lock before counting
  pthread_mutex_unlock(&probe);
  write(2, "ADAPTRACK_LOOP_BEGIN\n", 21);
  counting = 1;
  for (long k = 0; k < calls; ++k) {
    const double *row = states.data() + 2 * nv * (k % rows);
    const int status = adaptrack_step(c, (k % rows) * period, row, row + nv, tau.data());
    if (status & ADAPTRACK_ERROR) ++errors;
  }
  counting = 0;
  write(2, "ADAPTRACK_LOOP_END\n", 19);
  std::printf("allocations %ld releases %ld locks %ld errors %ld\n", allocations, releases, locks, errors);
  adaptrack_destroy(c);
  return 0;
}
"""

CALLS = 100_000


@pytest.fixture(scope="module")
def package(tmp_path_factory):
    compiler_or_skip()
    from adaptrack.deploy import build
    from adaptrack.engines.native import toolchain

    root = tmp_path_factory.mktemp("deploy_rt")
    prep = prepared("panda_payload", "simulation.duration=1.0")
    folder = export_to(prep, root / "panda")
    library = build(folder)
    allocating = build(
        folder, output=root / "allocating" / "libadaptrack_controller.so", extra=("-DADAPTRACK_TEST_ALLOCATE_IN_STEP",)
    )
    states = states_file(prep, root / "states.bin", rows=1000)
    chain = toolchain()
    harness = root / "harness.cpp"
    harness.write_text(HARNESS)
    programs = {}
    for label, lib in (("clean", library), ("allocating", allocating)):
        exe = root / f"harness_{label}"
        subprocess.run(
            [
                chain.compiler,
                "-O2",
                "-std=c++17",
                f"-I{folder / 'include'}",
                str(harness),
                "-o",
                str(exe),
                str(lib),
                f"-Wl,-rpath,{lib.parent}",
                f"-Wl,-rpath,{chain.libdir}",
                "-ldl",
                "-lpthread",
            ],
            check=True,
            capture_output=True,
        )
        programs[label] = exe
    return {
        "folder": folder,
        "library": library,
        "states": states,
        "programs": programs,
        "prep": prep,
        "result": prep.simulations[0].run(),
    }


def _count(package, label, controller="slotine_li", calls=CALLS):
    done = subprocess.run(
        [
            str(package["programs"][label]),
            str(package["folder"] / "controller.dat"),
            controller,
            str(package["states"]),
            str(calls),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    words = done.stdout.split()
    return dict(zip(words[::2], map(int, words[1::2])))


@pytest.mark.parametrize("controller", ["slotine_li", "fixed_model"])
def test_no_allocation_or_lock_in_step(package, controller):
    counts = _count(package, "clean", controller)
    assert counts == {"allocations": 0, "releases": 0, "locks": 0, "errors": 0}


def test_the_counter_sees_an_allocation_put_in_on_purpose(package):
    counts = _count(package, "allocating")
    assert counts["allocations"] == CALLS and counts["releases"] == CALLS and counts["errors"] == 0


def test_no_system_call_in_the_loop(package, tmp_path):
    if shutil.which("strace") is None:
        pytest.skip("strace is not installed")
    trace = tmp_path / "trace.txt"
    done = subprocess.run(
        [
            "strace",
            "-f",
            "-o",
            str(trace),
            str(package["programs"]["clean"]),
            str(package["folder"] / "controller.dat"),
            "slotine_li",
            str(package["states"]),
            "2000",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    if done.returncode != 0 and "ptrace" in done.stderr:
        pytest.skip(f"strace cannot trace here: {done.stderr.strip()[:120]}")
    lines = trace.read_text().splitlines()
    begin = next(i for i, line in enumerate(lines) if "ADAPTRACK_LOOP_BEGIN" in line)
    end = next(i for i, line in enumerate(lines) if "ADAPTRACK_LOOP_END" in line)
    assert lines[begin + 1 : end] == []


# -- statuses, safe torque, shaping ---------------------------------------------------------------------


@pytest.fixture()
def ctrl(package):
    from adaptrack.deploy import DeployedController

    return DeployedController(package["folder"], "slotine_li", library=package["library"])


def _state(package, k=10):
    result = package["result"]
    return k * 1e-3, np.asarray(result.q[k]), np.asarray(result.dq[k])


def test_first_call_flag_then_none(package, ctrl):
    from adaptrack.deploy import STATUS

    t, q, dq = _state(package)
    ctrl.step(t, q, dq)
    assert ctrl.status == STATUS["first_call"]
    ctrl.step(t + 1e-3, q, dq)
    assert ctrl.status == 0
    ctrl.reset()
    ctrl.step(t, q, dq)
    assert ctrl.status == STATUS["first_call"]


@pytest.mark.parametrize(
    "where, value, flag",
    [
        ("t", np.nan, "nonfinite_input"),
        ("q", np.nan, "nonfinite_input"),
        ("dq", np.inf, "nonfinite_input"),
        ("q", 10.0, "out_of_range"),
        ("dq", 1e3, "out_of_range"),
    ],
)
@pytest.mark.parametrize("safe_last", [False, True])
def test_bad_input_gives_an_error_status_and_the_safe_torque(package, ctrl, where, value, flag, safe_last):
    from adaptrack.deploy import STATUS

    ctrl.set_safety(safe_last=safe_last)
    t, q, dq = _state(package)
    good = ctrl.step(t, q, dq)
    before = ctrl.estimates
    bad = {"t": t, "q": q.copy(), "dq": dq.copy()}
    if where == "t":
        bad["t"] = value
    else:
        bad[where][3] = value
    tau = ctrl.step(bad["t"], bad["q"], bad["dq"])
    assert ctrl.status & STATUS[flag] and ctrl.error
    assert np.array_equal(tau, good if safe_last else np.zeros(7))
    assert np.array_equal(ctrl.estimates, before)  # not advanced
    ctrl.step(t + 1e-3, q, dq)
    assert ctrl.status == 0  # recovers; the first call was the good one


def test_desired_state_nonfinite_is_refused(package, ctrl):
    from adaptrack.deploy import STATUS

    t, q, dq = _state(package)
    tau = ctrl.update(q, dq, q, np.full(7, np.nan), np.zeros(7), t)
    assert ctrl.status & STATUS["nonfinite_input"] and np.array_equal(tau, np.zeros(7))


def test_effort_clamp_at_the_urdf_limits(package, ctrl):
    from adaptrack.deploy import STATUS

    t, q, dq = _state(package)
    free = ctrl.step(t, q + 0.4, dq)  # far off the trajectory: a large command
    limits = np.asarray(package["prep"].robot.model.effortLimit)
    assert np.any(np.abs(free) > limits)
    ctrl.reset()
    ctrl.set_safety(clamp_effort=True)
    tau = ctrl.step(t, q + 0.4, dq)
    assert ctrl.status & STATUS["effort_clamped"]
    assert np.array_equal(tau, np.clip(free, -limits, limits))


def test_torque_rate_limit(package, ctrl):
    from adaptrack.deploy import STATUS

    t, q, dq = _state(package)
    free = [ctrl.step(t + i * 1e-3, q, dq) for i in range(3)]
    ctrl.reset()
    limit = 1000.0  # N m/s, Franka's: 1 N m per 1 ms sample
    ctrl.set_safety(torque_rate_limit=limit, first_command_zero=True)
    out = [ctrl.step(t + i * 1e-3, q, dq) for i in range(3)]
    assert np.array_equal(out[0], np.zeros(7))  # the first command is zero
    assert ctrl.status & STATUS["rate_limited"]
    step = limit * 1e-3
    assert np.array_equal(out[1], np.clip(free[1], -step, step))
    assert np.array_equal(out[2], np.clip(free[2], out[1] - step, out[1] + step))


def test_external_trajectory_needs_the_desired_state(tmp_path):
    compiler_or_skip()
    # A quintic trajectory is not exported: the package says `trajectory external`.
    from adaptrack.control.trajectories import Quintic
    from adaptrack.deploy.datafile import DataWriter
    from adaptrack.deploy.package import _write_trajectory

    w = DataWriter()
    assert _write_trajectory(w, Quintic.__new__(Quintic)) == "external"
    assert "trajectory external" in w.text()


def test_create_refuses_a_bad_data_file_with_one_line(package, tmp_path):
    from adaptrack.deploy import DeployedController
    from adaptrack.errors import InvalidParameter

    bad = tmp_path / "pkg"
    shutil.copytree(package["folder"], bad, ignore=shutil.ignore_patterns("build"))
    text = (bad / "controller.dat").read_text().replace("lambda 49", "lambda 48", 1)
    (bad / "controller.dat").write_text(text)
    with pytest.raises(InvalidParameter, match=r"lambda' says 48 values, has 49|'lambda' has"):
        DeployedController(bad, "slotine_li", library=package["library"])
    with pytest.raises(InvalidParameter, match="no controller 'nope'"):
        DeployedController(package["folder"], "nope", library=package["library"])
