"""The on-disk cache of compiled CasADi Functions (ehsvctl.eha.jitcache)."""

import multiprocessing as mp
import os
import shutil
import subprocess
import sys
import textwrap

import casadi as ca
import numpy as np
import pytest

from ehsvctl.eha import jitcache

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")


def _fn(name="f", k=3.0):
    x = ca.SX.sym("x", 2)
    return ca.Function(name, [x], [ca.vertcat(ca.sin(x[0]) * x[1] + k, ca.sqrt(x[1]))],
                       ["x"], ["y"])  # fmt: skip


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("EHSVCTL_CACHE_DIR", str(tmp_path / "c"))
    return tmp_path / "c" / "jit"


def _libs(folder):
    return sorted(p.name for p in folder.glob("cf-*.so"))


def test_compiled_equals_the_virtual_machine_and_is_kept_on_disk(cache):
    f = _fn()
    g = jitcache.compiled(f)
    assert g.is_a("External") and g.name() == "f"
    for x in ([0.3, 2.0], [-1.2, 0.0], [4.0, 1e-300]):
        assert np.array_equal(np.asarray(g(x)), np.asarray(f(x)))  # same IEEE arithmetic
    assert len(_libs(cache)) == 1 and oct(cache.stat().st_mode & 0o777) == "0o700"
    jitcache.compiled(f)  # the same source: the same library
    assert len(_libs(cache)) == 1
    jitcache.compiled(_fn(k=4.0))  # another constant: another source, another library
    assert len(_libs(cache)) == 2


def test_a_later_process_loads_the_library_without_a_compiler(cache, tmp_path):
    """The point of the cache: a second process with the same graph finds the library
    (here no gcc is on PATH, so compiling would fail and warn)."""
    code = textwrap.dedent(
        """
        import numpy as np, ehsvctl
        from ehsvctl.eha import integrators
        r = ehsvctl.EHA("C5").simulate(t_end=0.3, solver="fast")
        print(r.stats["solver"], r.stats["jit"], integrators.jit_broken(), repr(float(r["x"][-1])))
        """
    )
    env = dict(os.environ, EHSVCTL_CACHE_DIR=str(cache.parent))
    first = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, timeout=300)  # fmt: skip
    assert first.returncode == 0, first.stderr[-2000:]
    assert first.stdout.split()[:3] == ["rosenbrock", "True", "False"]
    n = len(_libs(cache))
    assert n == 2  # the integrator and the output map
    again = subprocess.run([sys.executable, "-W", "error::RuntimeWarning", "-c", code],
                           env=dict(env, PATH=str(tmp_path)),
                           capture_output=True, text=True, timeout=300)  # fmt: skip
    assert again.returncode == 0, again.stderr[-2000:]
    assert again.stdout == first.stdout  # same solver, compiled, same result to the bit
    assert len(_libs(cache)) == n


def test_without_a_compiler_it_is_a_compile_error_and_nothing_is_left(cache, monkeypatch):
    monkeypatch.setenv("EHSVCTL_CC", "/nonexistent/cc")
    with pytest.raises(jitcache.CompileError, match="/nonexistent/cc"):
        jitcache.compiled(_fn("nocc"))
    assert list(cache.iterdir()) == []


def test_a_damaged_library_is_compiled_again(cache):
    f = _fn("dmg")
    jitcache.compiled(f)
    (lib,) = cache.glob("cf-dmg-*.so")
    lib.write_bytes(b"\x7fELF not really")  # a truncated or foreign file
    with pytest.warns(RuntimeWarning, match="bytes that differ from the build's"):
        g = jitcache.compiled(f)  # (dlopen caches by path only what it loaded)
    assert np.array_equal(np.asarray(g([0.5, 2.0])), np.asarray(f([0.5, 2.0])))
    assert lib.read_bytes()[:4] == b"\x7fELF" and lib.stat().st_size > 1000


def test_off_compiles_into_the_scratch_directory(tmp_path, monkeypatch):
    from ehsvctl import _scratch

    monkeypatch.setenv("EHSVCTL_CACHE_DIR", "off")
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    assert jitcache.cache_dir() is None
    jitcache.compiled(_fn("offf"))
    assert list(_scratch.scratch_dir().glob("cf-offf-*.so"))
    assert list(tmp_path.iterdir()) == []


def test_default_folder_follows_xdg_then_home(tmp_path, monkeypatch):
    monkeypatch.delenv("EHSVCTL_CACHE_DIR", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "h"))
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    assert jitcache.cache_dir() == tmp_path / "h" / ".cache" / "ehsvctl" / "jit"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert jitcache.cache_dir() == tmp_path / "x" / "ehsvctl" / "jit"


def test_the_folder_keeps_the_most_recently_used(cache, monkeypatch):
    monkeypatch.setattr(jitcache, "KEEP", 2)
    for k, name in enumerate(("ka", "kb", "kc")):
        jitcache.compiled(_fn(name))
        for p in cache.glob(f"cf-{name}-*.so"):  # distinct, increasing use times
            os.utime(p, (1e9 + k, 1e9 + k))
    jitcache.compiled(_fn("ka"))  # used again: now the newest
    names = {p.split("-")[1] for p in _libs(cache)}
    assert names == {"ka", "kc"}
    leftover = cache / ".tmp-dead.so"  # what a compile killed an hour ago leaves
    leftover.write_bytes(b"")
    os.utime(leftover, (1e9, 1e9))
    jitcache.compiled(_fn("kd"))
    assert not leftover.exists()


def _compile_in_child(q):
    g = jitcache.compiled(_fn("race"))
    q.put(float(g([1.0, 4.0])[1]))


def test_processes_compiling_the_same_function_at_once_agree(cache):
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    procs = [ctx.Process(target=_compile_in_child, args=(q,)) for _ in range(3)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
        assert p.exitcode == 0
    assert [q.get(timeout=5) for _ in procs] == [2.0, 2.0, 2.0]
    assert len(_libs(cache)) == 1 and not list(cache.glob(".tmp-*"))


def test_the_compiled_fast_solver_equals_casadis_own_jit(cache):
    """The cached library is the code CasADi's JIT compiles: the C5 seed bench with
    solver='fast' through it equals the Rosenbrock integrator built with jit=True."""
    from ehsvctl.eha import EHA, integrators, seed_scenario

    eha = EHA("C5", mass=333.0)
    res = eha.simulate(seed_scenario(), solver="fast")
    keys = [k for k in integrators._CACHE if k[0] == eha.cache_key and k[1] == "rosenbrock"]
    (plan_key,) = keys
    tout, groups, opts = np.frombuffer(plan_key[2]), plan_key[3], dict(plan_key[4])
    sopts = integrators._options(eha, "rosenbrock", dict(opts, jit=True), groups)
    dae = integrators.cut_exp_tails(eha.dae("closed").dae_dict(), integrators.EXP_FLOOR)
    from ehsvctl._scratch import jit_workdir

    with jit_workdir():
        F = ca.integrator("own", "rosenbrock", dae, 0.0, tout, sopts)
    B = integrators.cached(plan_key)
    assert B.f.is_a("External") and B.compiled
    u = B.args["u"][0].reshape(B.args["u"][1], order="F")
    x0 = eha.initial_state(0.02, 0.0, 20e6)[0]
    ours, own = B.f(x0=x0, u=u)["xf"], F(x0=x0, u=u)["xf"]
    assert np.array_equal(np.asarray(ours), np.asarray(own))
    assert res.stats["solver"] == "rosenbrock" and res.stats["jit"]


def test_a_cache_folder_that_cannot_be_written_falls_back_to_the_scratch_dir(cache):
    from ehsvctl import _scratch

    cache.parent.mkdir(parents=True)
    cache.write_text("a file where the folder should be")  # mkdir and writes fail
    g = jitcache.compiled(_fn("rofs"))
    assert np.array_equal(np.asarray(g([0.2, 3.0])), np.asarray(_fn("rofs")([0.2, 3.0])))
    assert list(_scratch.scratch_dir().glob("cf-rofs-*.so"))


def test_a_full_cache_folder_falls_back_to_the_scratch_dir(cache, monkeypatch):
    """A write that fails in the cache folder (disk full; root ignores permissions,
    so the failure is injected) compiles into the process's scratch directory."""
    import errno

    from ehsvctl import _scratch

    real = jitcache._compile

    def full_disk(src, cmd, target, name):
        if cache in target.parents:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(src, cmd, target, name)

    monkeypatch.setattr(jitcache, "_compile", full_disk)
    g = jitcache.compiled(_fn("full"))
    assert float(g([0.0, 4.0])[1]) == 2.0
    assert list(_scratch.scratch_dir().glob("cf-full-*.so")) and not _libs(cache)


def test_the_enclosing_budget_stops_gcc(cache):
    """gcc runs under the command's budget: past it, gcc is killed and the budget's
    BudgetExceeded names it; no library is left behind (gcc is slowed by a huge source)."""
    from ehsvctl import guard
    from ehsvctl.errors import BudgetExceeded

    x = ca.SX.sym("x")
    y = x
    for k in range(20000):  # ~2-10 s of gcc -O2
        y = ca.sin(y) * (1.0 + k * 1e-9) + ca.cos(y + k)
    f = ca.Function("slowcc", [x], [y])
    with pytest.raises(BudgetExceeded, match=r"compile stopped .* budget max_wall_time=0.3 s"):
        with guard.budget("simulate", "C5", 0.3):
            jitcache.compiled(f)
    assert not _libs(cache) and not list(cache.glob(".tmp-*"))
    # no compiler pass (cc1 runs as gcc's child) outlives the call
    assert _running_on(str(cache)) == []


def _running_on(path: str) -> list[str]:
    """Command lines of live (not zombie) processes that name ``path`` (Linux /proc)."""
    from pathlib import Path

    out = []
    for d in Path("/proc").glob("[0-9]*"):
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):
            continue
        if path in cmd and state != "Z":
            out.append(cmd)
    return out


# -- a cached library proves its bytes before dlopen ----------------------------------------
def _build_elsewhere(cache, *fns):
    """Compile ``fns`` (names, k) into ``cache`` in another process: this one never
    dlopen()ed those paths, so it loads whatever file is there."""
    code = "import sys; from tests.test_jitcache import _fn; from ehsvctl.eha import jitcache\n"
    code += "".join(f"jitcache.compiled(_fn({n!r}, {k!r}))\n" for n, k in fns)
    env = dict(os.environ, EHSVCTL_CACHE_DIR=str(cache.parent))
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=300, cwd=os.path.dirname(os.path.dirname(__file__)))  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]


def _lib_of(cache, f):
    name = f"cf-{f.name()}-"
    cg = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
    cg.add(f)
    key = jitcache._key(cg.dump(), jitcache._compiler())
    return cache / f"{name}{key}.so"


@pytest.mark.parametrize("how", ["truncated", "flipped", "swapped", "swapped with its record"])
def test_a_tampered_library_is_quarantined_and_rebuilt_before_loading(cache, how):
    """A truncated or flipped library would crash dlopen (SIGBUS/SIGSEGV); one
    swapped for another parameter set's (k = 4 instead of 3, the same Function
    name and signature) would load and give the other set's numbers."""
    a, b = _fn("sw", 3.0), _fn("sw", 4.0)
    _build_elsewhere(cache, ("sw", 3.0), ("sw", 4.0))
    lib_a, lib_b = _lib_of(cache, a), _lib_of(cache, b)
    assert lib_a.exists() and lib_b.exists() and lib_a != lib_b
    data = lib_a.read_bytes()
    if how == "truncated":
        lib_a.write_bytes(data[: len(data) // 3])
    elif how == "flipped":
        mid = len(data) // 2
        lib_a.write_bytes(
            data[:mid] + bytes(c ^ 0xFF for c in data[mid : mid + 64]) + data[mid + 64 :]
        )
    else:
        shutil.copyfile(lib_b, lib_a)
        if how == "swapped with its record":
            shutil.copyfile(jitcache._sidecar(lib_b), jitcache._sidecar(lib_a))
    with pytest.warns(RuntimeWarning, match=r"cached library .*cf-sw-.*has .*moved aside"):
        g = jitcache.compiled(a)
    x = [0.3, 2.0]
    assert np.array_equal(np.asarray(g(x)), np.asarray(a(x)))  # k = 3's numbers, not 4's
    assert float(g(x)[0]) != float(b(x)[0])
    assert (cache / f".bad-{lib_a.name}").exists()
    assert jitcache._verify(lib_a) is None  # rebuilt with its own record


def test_a_library_without_a_record_is_not_loaded(cache):
    f = _fn("norec")
    jitcache.compiled(f)
    (lib,) = cache.glob("cf-norec-*.so")
    jitcache._sidecar(lib).unlink()
    assert jitcache._verify(lib) == "no recorded digest"


@pytest.mark.parametrize("mode", [0o770, 0o707, 0o777])
def test_a_cache_folder_others_may_write_is_refused_with_one_line(cache, mode, tmp_path):
    cache.mkdir(parents=True)
    cache.chmod(mode)
    with pytest.raises(ValueError, match=rf"JIT cache folder {cache} is writable by group or "
                       rf"others \(mode {mode:04o}\).*chmod go-w"):  # fmt: skip
        jitcache.compiled(_fn("open"))
    assert not list(cache.iterdir())
    spec = tmp_path / "s.toml"
    spec.write_text(textwrap.dedent(
        """
        [study]
        samples = 2
        metrics = ["x_max"]
        solver = "fast"
        [factors]
        mass = { range = [200.0, 400.0] }
        [scenario]
        t_end = 0.05
        com = [[0.0, 0.01]]
        load = [[0.0, 0.0]]
        psr = [[0.0, 2e7]]
        """))  # fmt: skip
    env = dict(os.environ, EHSVCTL_CACHE_DIR=str(cache.parent))
    r = subprocess.run([sys.executable, "-m", "ehsvctl", "study", "run", str(spec), "--out",
                        str(tmp_path / "out"), "--workers", "1", "--no-progress"],
                       env=env, capture_output=True, text=True, timeout=300)  # fmt: skip
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr[-2000:]
    assert lines[0].startswith("ehsvctl: error: the JIT cache folder"), lines
    assert not (tmp_path / "out").exists()


def test_a_library_that_crashes_its_loader_is_quarantined_by_the_next_process(cache, tmp_path):
    """A library whose bytes match its record but whose load kills the process
    (a constructor that segfaults stands for a miscompiled library): the process
    dies once, the next one moves the library aside and compiles it again."""
    f = _fn("boom")
    _build_elsewhere(cache, ("boom", 3.0))
    lib = _lib_of(cache, f)
    src = tmp_path / "boom.c"
    src.write_text(
        "#include <signal.h>\n"
        "__attribute__((constructor)) static void boom(void) { raise(SIGSEGV); }\n"
    )
    subprocess.run(["gcc", "-shared", "-fPIC", str(src), "-o", str(lib)], check=True)
    record = {"key": jitcache._lib_key(lib), "sha256": jitcache._sha256(lib)}
    jitcache._sidecar(lib).write_text(__import__("json").dumps(record))
    code = "from tests.test_jitcache import _fn; from ehsvctl.eha import jitcache\n"
    code += "print(float(jitcache.compiled(_fn('boom', 3.0))([0.0, 4.0])[1]))\n"
    env = dict(os.environ, EHSVCTL_CACHE_DIR=str(cache.parent))
    root = os.path.dirname(os.path.dirname(__file__))
    first = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                           timeout=300, cwd=root)  # fmt: skip
    assert first.returncode == -11, first.stderr[-2000:]  # SIGSEGV inside dlopen
    again = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                           timeout=300, cwd=root)  # fmt: skip
    assert again.returncode == 0 and again.stdout.strip() == "2.0", again.stderr[-2000:]
    assert "crashed process" in again.stderr and (cache / f".bad-{lib.name}").exists()
    assert not list(cache.glob(".loading-*"))
