"""A native front library that lets a slave report ``fmi2Error`` from its variable access calls.

PythonFMU 0.7's export library maps the outcome of a Python ``set_real`` / ``set_integer`` /
``set_boolean`` / ``set_string`` (and of the getters) to a status as follows: a normal return is
``fmi2OK`` whatever the method returns (the value is discarded), an exception escaping the
method is ``fmi2Fatal`` and also releases the Python slave object (the instance is dead, the
next call on it crashes). There is no way to return ``fmi2Error`` from Python.

So every FMU gets, on platforms where a C compiler is available at build time (linux64 here), a
small front library as ``binaries/<platform>/<modelIdentifier>.so``. It exports the 34 FMI 2.0
functions and forwards each of them to PythonFMU's library, renamed :data:`INNER_NAME` and loaded
from the same folder. For the variable access functions it clears a thread-local flag before
forwarding and returns ``fmi2Error`` if the slave raised it meanwhile: the slave's Python code
calls :data:`FLAG_FUNCTION` of the front library (found with ``dlopen(RTLD_NOLOAD)``, see
``tb_slavebase``) when it rejects a call. The flag is thread-local because the Python code runs
on the caller's thread, so two host threads never see each other's flag.

The front library also serves valid ``fmi2GetReal`` / ``fmi2SetReal`` calls itself, without
entering Python: each instance's component is a small front structure holding PythonFMU's
component and, once the slave has asked for them (:data:`FAST_FUNCTION`, called from the
slave's constructor inside ``fmi2Instantiate`` on the same thread), the variable values (one
``double`` per value reference, owned by the front library and freed in ``fmi2FreeInstance``),
a flag byte per value reference (:data:`FAST_READ`, :data:`FAST_WRITE`, kept current by the
slave) and four control integers (enabled, lazy outputs stale, first lazy value reference,
``fmi2DoStep`` served here). A slave may register a compiled step function and its context in the
structure: ``fmi2DoStep`` then calls it without entering Python, and forwards the call to
PythonFMU's library whenever the function declines it (it returns non-zero, having changed
nothing), so that errors, logging and discarded steps stay the slave's.

FMU states: a slave whose whole rollback state lives in a few flat arrays while it runs (its value
buffer and work array; nothing in Python objects changes) registers them as regions, with an
optional compiled ``prepare`` function that completes the state first (:data:`FAST_FUNCTION`'s
structure, ``ctl[4]``). ``fmi2GetFMUstate`` is then a ``malloc`` and a copy of the regions,
``fmi2SetFMUstate`` a copy back (into an instance whose regions have the same sizes, else
``fmi2Error``), ``fmi2FreeFMUstate`` a ``free``, and such a state serialises as 8 magic bytes, the
lazy flag and the copy. Any other save goes to PythonFMU's library, whose state is wrapped so that
the two kinds are told apart; its serialisation stays Python's. A registered ``refresh`` function
computes stale lazy outputs on the first ``fmi2GetReal`` that reads them (``ctl[5]``).
A call that is not plainly valid (an unknown reference, a variable that cannot be written now,
a stale lazy output, a disabled instance) goes to PythonFMU's library as before, so every error
is still reported by the slave.

Without a compiler the FMU keeps PythonFMU's library as it is (invalid calls are logged and
return ``fmi2OK``); the build logs a warning.
"""
from __future__ import annotations

import functools
import hashlib
import logging
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

from .front_states import SERIAL_MAGIC, STATES

log = logging.getLogger(__name__)

#: File name of PythonFMU's export library inside the FMU, next to the front library.
INNER_NAME = "pythonfmu-export.so"
#: Function of the front library that marks the current call as rejected (fmi2Error).
FLAG_FUNCTION = "tb_fmi2_reject_call"
#: Function of the front library that gives the slave its value buffers (``tb_fast *`` or NULL).
FAST_FUNCTION = "tb_fmi2_fast_buffers_v3"  # v3: state regions, prepare and refresh functions, ctl[8]
#: Flag bits of a value reference in the front library's table.
FAST_READ, FAST_WRITE = 1, 2
#: Platform folders (FMI 2.0 names) the front library is compiled for.
PLATFORMS = ("linux64",)
#: How :func:`install` lays out the FMU's binaries (part of the build key: 2, other platforms removed).
PACKAGING = 2

# Signatures of the forwarded functions: (return type, name, parameter list, argument names).
# FMI 2.0 types spelled out: component and states are pointers, Boolean and enums are int,
# value references unsigned int, statuses int (fmi2OK 0 ... fmi2Error 3, fmi2Fatal 4).
_C = "void *c"
_FORWARD = [
    ("const char *", "fmi2GetTypesPlatform", "void", ""),
    ("const char *", "fmi2GetVersion", "void", ""),
    ("int", "fmi2SetDebugLogging", f"{_C}, int on, size_t n, const char *const cats[]", "c, on, n, cats"),
    ("void *", "fmi2Instantiate", "const char *name, int type, const char *guid, const char *res, "
     "const void *callbacks, int visible, int logging_on", "name, type, guid, res, callbacks, visible, logging_on"),
    ("void", "fmi2FreeInstance", _C, "c"),
    ("int", "fmi2SetupExperiment", f"{_C}, int tol_defined, double tol, double t0, int stop_defined, double t1",
     "c, tol_defined, tol, t0, stop_defined, t1"),
    ("int", "fmi2EnterInitializationMode", _C, "c"),
    ("int", "fmi2ExitInitializationMode", _C, "c"),
    ("int", "fmi2Terminate", _C, "c"),
    ("int", "fmi2Reset", _C, "c"),
    ("int", "fmi2GetFMUstate", f"{_C}, void **s", "c, s"),
    ("int", "fmi2SetFMUstate", f"{_C}, void *s", "c, s"),
    ("int", "fmi2FreeFMUstate", f"{_C}, void **s", "c, s"),
    ("int", "fmi2SerializedFMUstateSize", f"{_C}, void *s, size_t *n", "c, s, n"),
    ("int", "fmi2SerializeFMUstate", f"{_C}, void *s, char *b, size_t n", "c, s, b, n"),
    ("int", "fmi2DeSerializeFMUstate", f"{_C}, const char *b, size_t n, void **s", "c, b, n, s"),
    ("int", "fmi2GetDirectionalDerivative", f"{_C}, const unsigned *u, size_t nu, const unsigned *k, size_t nk, "
     "const double *dk, double *du", "c, u, nu, k, nk, dk, du"),
    ("int", "fmi2SetRealInputDerivatives", f"{_C}, const unsigned *vr, size_t n, const int *o, const double *v",
     "c, vr, n, o, v"),
    ("int", "fmi2GetRealOutputDerivatives", f"{_C}, const unsigned *vr, size_t n, const int *o, double *v",
     "c, vr, n, o, v"),
    ("int", "fmi2DoStep", f"{_C}, double t, double h, int no_prior", "c, t, h, no_prior"),
    ("int", "fmi2CancelStep", _C, "c"),
    ("int", "fmi2GetStatus", f"{_C}, int kind, int *v", "c, kind, v"),
    ("int", "fmi2GetRealStatus", f"{_C}, int kind, double *v", "c, kind, v"),
    ("int", "fmi2GetIntegerStatus", f"{_C}, int kind, int *v", "c, kind, v"),
    ("int", "fmi2GetBooleanStatus", f"{_C}, int kind, int *v", "c, kind, v"),
    ("int", "fmi2GetStringStatus", f"{_C}, int kind, const char **v", "c, kind, v"),
]
# Variable access: forwarded with the thread-local rejection flag.
_CHECKED = [
    ("fmi2GetReal", "double *"), ("fmi2GetInteger", "int *"), ("fmi2GetBoolean", "int *"),
    ("fmi2GetString", "const char **"), ("fmi2SetReal", "const double *"), ("fmi2SetInteger", "const int *"),
    ("fmi2SetBoolean", "const int *"), ("fmi2SetString", "const char *const *"),
]

_HEAD = r"""/* Front library of a trainbridge FMU: forwards FMI 2.0 calls to PythonFMU's library, turns a
   variable access the slave rejected into fmi2Error and serves valid real variable access from
   the slave's value buffer (generated by trainbridge). */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define TB_ERROR 3
#define TB_FATAL 4
#define TB_READ %(read)d
#define TB_WRITE %(write)d

#define TB_REGIONS 4
#define TB_STATE_C 0x7462737461746531ULL  /* a state saved here: copies of the registered regions */
#define TB_STATE_PY 0x7462737461746570ULL /* a state saved by PythonFMU's library (inner) */
static const char tb_serial_magic[8] = {%(magic)s}; /* front_states.SERIAL_MAGIC */

/* One instance: PythonFMU's component and the value buffers the slave asked for. */
typedef struct {
    void *inner;
    size_t n;
    double *values;
    unsigned char *flags;
    /* enabled, lazy outputs stale, first lazy value reference, doStep served here, states saved
       here, lazy outputs computed here, spare, spare */
    int ctl[8];
    int (*step)(void *, double, double); /* the slave's compiled step: 0 done, else go to Python */
    void *step_ctx;
    int (*prepare)(void *); /* completes the state before a save: 0 done, else the save goes to Python */
    int (*refresh)(void *); /* computes the lazy outputs (clears ctl[1]): 0 done, else go to Python */
    void *aux_ctx;
    size_t n_regions;
    void *region[TB_REGIONS]; /* the slave's whole rollback state while ctl[4] is set */
    size_t region_bytes[TB_REGIONS];
} tb_fast;

/* Every state handed to the host: a copy of the regions, or PythonFMU's state. */
typedef struct {
    unsigned long long magic;
    void *inner;
    size_t bytes;
    long long lazy;
    long long n_regions; /* the layout: a copy is restored only into regions of the same sizes */
    long long region_bytes[TB_REGIONS];
    double data[];
} tb_state;
#define TB_SERIAL_HEAD (8 + 8 * (2 + TB_REGIONS)) /* magic, lazy, n_regions, region_bytes */

static void *tb_inner;
static __thread int tb_rejected;
static __thread tb_fast *tb_pending;

__attribute__((visibility("default"))) void %(flag)s(void) { tb_rejected = 1; }

/* Called by the slave's constructor (inside fmi2Instantiate, on its thread): n values. */
__attribute__((visibility("default"))) tb_fast *%(fast)s(size_t n)
{
    tb_fast *w = tb_pending;
    if (w == NULL || w->values != NULL || n == 0) return NULL;
    w->values = calloc(n, sizeof(double));
    w->flags = calloc(n, 1);
    if (w->values == NULL || w->flags == NULL) {
        free(w->values);
        free(w->flags);
        w->values = NULL;
        w->flags = NULL;
        return NULL;
    }
    w->n = n;
    return w;
}

static void *tb_symbol(const char *name)
{
    return tb_inner ? dlsym(tb_inner, name) : NULL;
}

static void *tb_in(void *c) { return c ? ((tb_fast *)c)->inner : NULL; }

/* PythonFMU 0.7's library keeps its interpreter state in a namespace-scope shared_ptr and drops it
   in an ELF destructor. Its C++ runtime makes the library unloadable (GNU unique symbols), so a
   process that exits with the FMU loaded runs the shared_ptr's static destructor first (an exit
   handler) and then the ELF destructor, which assigns to the destroyed object: a write into freed
   heap memory that now and then aborts the exit ("corrupted double-linked list"). Drop the state
   through the library's own exported function before either runs; twice is harmless. */
static void tb_release_python(void)
{
    void (*release)(void);
    if (tb_inner == NULL) return;
    *(void **)&release = dlsym(tb_inner, "finalizePythonInterpreter");
    if (release != NULL) release();
}

__attribute__((constructor)) static void tb_load(void)
{
    Dl_info info;
    char path[4096];
    const char *slash;
    size_t dir;
    if (!dladdr((void *)&tb_load, &info) || info.dli_fname == NULL) return;
    slash = strrchr(info.dli_fname, '/');
    dir = slash ? (size_t)(slash - info.dli_fname) + 1 : 0;
    if (dir + sizeof("%(inner)s") > sizeof(path)) return;
    memcpy(path, info.dli_fname, dir);
    memcpy(path + dir, "%(inner)s", sizeof("%(inner)s"));
    tb_inner = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (tb_inner == NULL) fprintf(stderr, "trainbridge FMU: cannot load %%s: %%s\n", path, dlerror());
    else atexit(tb_release_python); /* registered after the library's static destructors: runs before them */
}

/* The host unloads the FMU's library: unload PythonFMU's with it, as without the front. */
__attribute__((destructor)) static void tb_unload(void)
{
    tb_release_python();
    if (tb_inner != NULL) dlclose(tb_inner);
    tb_inner = NULL;
}

__attribute__((visibility("default"))) void *fmi2Instantiate(const char *name, int type, const char *guid,
    const char *res, const void *callbacks, int visible, int logging_on)
{
    static void *(*f)(const char *, int, const char *, const char *, const void *, int, int);
    tb_fast *w;
    if (f == NULL && (*(void **)&f = tb_symbol("fmi2Instantiate")) == NULL) return NULL;
    w = calloc(1, sizeof(tb_fast));
    if (w == NULL) return NULL;
    tb_pending = w;
    w->inner = f(name, type, guid, res, callbacks, visible, logging_on);
    tb_pending = NULL;
    if (w->inner == NULL) {
        free(w->values);
        free(w->flags);
        free(w);
        return NULL;
    }
    return w;
}

__attribute__((visibility("default"))) void fmi2FreeInstance(void *c)
{
    static void (*f)(void *);
    tb_fast *w = c;
    if (w == NULL) return;
    if (f != NULL || (*(void **)&f = tb_symbol("fmi2FreeInstance")) != NULL) f(w->inner);
    free(w->values);
    free(w->flags);
    free(w);
}

/* A step the slave's compiled function can take (enabled, registered, it returns 0) is served
   here; any other, or one it declines (non-finite inputs, another step size), goes to Python. */
__attribute__((visibility("default"))) int fmi2DoStep(void *c, double t, double h, int no_prior)
{
    static int (*f)(void *, double, double, int);
    tb_fast *w = c;
    if (w != NULL && w->ctl[0] && w->ctl[3] && w->step != NULL && w->step(w->step_ctx, t, h) == 0) return 0;
    if (f == NULL && (*(void **)&f = tb_symbol("fmi2DoStep")) == NULL) return TB_FATAL;
    return f(tb_in(c), t, h, no_prior);
}

/* Valid real access served here: every reference known and allowed (1), else 0 (go to Python).
   Stale lazy outputs are computed first by the slave's compiled function, where it has one. */
static int tb_fast_get(tb_fast *w, const unsigned *vr, size_t n, double *v)
{
    size_t i;
    int lazy = 0;
    if (w == NULL || !w->ctl[0] || w->values == NULL) return 0;
    for (i = 0; i < n; i++) {
        unsigned r = vr[i];
        if (r >= w->n || !(w->flags[r] & TB_READ)) return 0;
        if (w->ctl[1] && r >= (unsigned)w->ctl[2]) lazy = 1;
    }
    if (lazy && !(w->ctl[5] && w->refresh != NULL && w->refresh(w->aux_ctx) == 0 && !w->ctl[1])) return 0;
    for (i = 0; i < n; i++) v[i] = w->values[vr[i]];
    return 1;
}

static int tb_fast_set(tb_fast *w, const unsigned *vr, size_t n, const double *v)
{
    size_t i;
    if (w == NULL || !w->ctl[0] || w->values == NULL) return 0;
    for (i = 0; i < n; i++) {
        unsigned r = vr[i];
        if (r >= w->n || !(w->flags[r] & TB_WRITE)) return 0;
    }
    for (i = 0; i < n; i++) w->values[vr[i]] = v[i];
    return 1;
}
"""


def _forwarder(ret: str, name: str, params: str, args: str) -> str:
    fail = {"void": "return;", "int": "return TB_FATAL;"}.get(ret, "return NULL;")
    # the host's component is the front structure: PythonFMU gets its own
    call = f"f({args.replace('c, ', 'tb_in(c), ', 1) if args.startswith('c') else args})"
    if args == "c":
        call = "f(tb_in(c))"
    body = f"{call};" if ret == "void" else f"return {call};"
    return (f"__attribute__((visibility(\"default\"))) {ret} {name}({params})\n{{\n"
            f"    static {ret} (*f)({params});\n"
            f"    if (f == NULL && (*(void **)&f = tb_symbol(\"{name}\")) == NULL) {fail}\n"
            f"    {body}\n}}\n")


def _checked(name: str, values: str) -> str:
    params = f"{_C}, const unsigned *vr, size_t n, {values}v"
    fast = {"fmi2GetReal": "    if (tb_fast_get(c, vr, n, v)) return 0;\n",
            "fmi2SetReal": "    if (tb_fast_set(c, vr, n, v)) return 0;\n"}.get(name, "")
    return (f"__attribute__((visibility(\"default\"))) int {name}({params})\n{{\n"
            f"    static int (*f)({params});\n"
            f"    int status;\n"
            f"{fast}"
            f"    if (f == NULL && (*(void **)&f = tb_symbol(\"{name}\")) == NULL) return TB_FATAL;\n"
            f"    tb_rejected = 0;\n"
            f"    status = f(tb_in(c), vr, n, v);\n"
            f"    if (tb_rejected && status < TB_ERROR) status = TB_ERROR;\n"
            f"    tb_rejected = 0;\n"
            f"    return status;\n}}\n")


#: Functions :data:`_HEAD` defines itself (the others are generated forwarders).
_SERVED = ("fmi2Instantiate", "fmi2FreeInstance", "fmi2DoStep", "fmi2GetFMUstate", "fmi2SetFMUstate",
           "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate")


def source() -> str:
    """The C source of the front library."""
    parts = [_HEAD % {"flag": FLAG_FUNCTION, "inner": INNER_NAME, "fast": FAST_FUNCTION, "read": FAST_READ,
                      "write": FAST_WRITE,
                      "magic": ", ".join(f"'{chr(b)}'" for b in SERIAL_MAGIC)}, STATES]
    parts += [_forwarder(*f) for f in _FORWARD if f[1] not in _SERVED]
    parts += [_checked(*f) for f in _CHECKED]
    return "\n".join(parts)


def source_hash() -> str:
    """Hash (12 hex digits) of the front library's source (part of every FMU's build key)."""
    return hashlib.sha256(source().encode()).hexdigest()[:12]


def _compiler() -> str | None:
    for cc in ("cc", "gcc", "clang"):
        path = shutil.which(cc)
        if path:
            return path
    return None


@functools.lru_cache(maxsize=1)
def _compiled() -> bytes | None:
    """The front library for linux64 (compiled once per process), or None without a compiler."""
    cc = _compiler()
    if cc is None:
        log.warning("no C compiler: FMUs keep PythonFMU's library (invalid set calls return fmi2OK)")
        return None
    with tempfile.TemporaryDirectory(prefix="tb_shim_") as tmp:
        src, lib = Path(tmp) / "front.c", Path(tmp) / "front.so"
        src.write_text(source(), encoding="utf-8")
        run = subprocess.run([cc, "-shared", "-fPIC", "-O2", "-fvisibility=hidden", "-o", str(lib), str(src), "-ldl"],
                             capture_output=True, text=True)
        if run.returncode != 0:
            log.warning("compiling the FMU front library failed (FMUs keep PythonFMU's library): %s", run.stderr)
            return None
        return lib.read_bytes()


def _other_platform(name: str) -> bool:
    """Whether an archive entry is a binary of a platform other than those of :data:`PLATFORMS`."""
    parts = name.split("/")
    return len(parts) > 2 and parts[0] == "binaries" and parts[1] not in PLATFORMS


def install(fmu: Path) -> bool:
    """Put the front library into ``fmu`` (rewritten in place); True if it was installed.

    ``binaries/linux64/<id>.so`` (PythonFMU's library) becomes ``binaries/linux64/`` +
    :data:`INNER_NAME` and the front library takes its name. The libraries PythonFMU ships for
    other platforms (``binaries/win64``, ...) are removed: they lack the front library (an invalid
    call would return fmi2OK there) and the FMU's Python environment is this machine's, so the FMU
    claims only the platform it works on.
    """
    front = _compiled()
    if front is None:
        return False
    fmu = Path(fmu)
    with zipfile.ZipFile(fmu) as zf:
        entries = [(info, zf.read(info)) for info in zf.infolist()]
    names = {info.filename for info, _ in entries}
    libs = [n for n in names if n.startswith("binaries/linux64/") and n.endswith(".so")]
    if len(libs) != 1:
        log.warning("%s: expected one linux64 library, found %s; front library not installed", fmu.name, libs)
        return False
    lib = libs[0]
    inner = lib.rsplit("/", 1)[0] + "/" + INNER_NAME
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for info, data in entries:
            if info.filename == lib:
                zf.writestr(inner, data)
                zf.writestr(lib, front)
            elif not _other_platform(info.filename):
                zf.writestr(info, data)
    tmp.replace(fmu)
    return True
