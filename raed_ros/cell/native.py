"""
A compiled stepping loop: the same Chipmunk calls as the Python loop, minus Python.

Stepping in Python costs ~0.6 us per step on top of Chipmunk's own ~2 us: a
third of an episode. This module compiles (once, with cffi and the system C
compiler) a 20-line C loop that calls ``cpSpaceStep`` and ``cpBodyGetPosition``
through function pointers taken from pymunk's own library, so nothing links
against Chipmunk and the calls, their order and their arguments are exactly
those of the Python loop: results are bit-identical (tested). Without a
compiler, or with ``RAED_NATIVE=0`` in the environment, :func:`load` returns
None and the Python loop runs instead.

The build lands in ``$RAED_NATIVE_CACHE`` (default ``~/.cache/raed_ros``), in a
directory named after a hash of the source and the Python ABI; it is built in a
temporary directory and moved into place atomically, so concurrent processes
never see half a library.
"""

import hashlib
import importlib.util
import os
import pathlib
import shutil
import sys
import sysconfig
import tempfile

MODULE = '_raed_native'
CDEF = """
typedef struct { double x, y; } raed_vect;
int raed_run_steps(uintptr_t step, uintptr_t getpos, uintptr_t space, double dt,
                   int steps, int stride, uintptr_t *bodies, int n_bodies, double *out);
void raed_set_damping(uintptr_t update, uintptr_t getvel, uintptr_t setvel, double damping);
void raed_damped_velocity(void *body, raed_vect gravity, double damping, double dt);
int raed_thin(const double *xy, int n, double spacing, int *keep);
"""
SOURCE = r"""
#include <math.h>
#include <stdint.h>
typedef struct { double x, y; } raed_vect;   /* cpVect */
typedef void (*raed_step_fn)(void *, double);
typedef raed_vect (*raed_getpos_fn)(void *);

/* Step `steps` times; every `stride` steps store each body's position in out. */
int raed_run_steps(uintptr_t step, uintptr_t getpos, uintptr_t space, double dt,
                   int steps, int stride, uintptr_t *bodies, int n_bodies, double *out)
{
    raed_step_fn step_fn = (raed_step_fn)step;
    raed_getpos_fn get_fn = (raed_getpos_fn)getpos;
    int records = 0;
    for (int done = 0; done + stride <= steps; done += stride) {
        for (int k = 0; k < stride; k++) {
            step_fn((void *)space, dt);
        }
        for (int b = 0; b < n_bodies; b++) {
            raed_vect p = get_fn((void *)bodies[b]);
            *out++ = p.x;
            *out++ = p.y;
        }
        records++;
    }
    return records;
}

/* Box2D's linear damping as a Chipmunk velocity function: integrate forces
   (Chipmunk's own update, no space damping), then v *= 1 / (1 + c dt), which is
   b2Island::Solve's order. Angular velocity is left undamped (Box2D default 0).
   One damping value per process: every damped body has the paper's 1.8. */
typedef void (*raed_update_fn)(void *, raed_vect, double, double);
typedef raed_vect (*raed_getvel_fn)(void *);
typedef void (*raed_setvel_fn)(void *, raed_vect);
static raed_update_fn update_fn;
static raed_getvel_fn getvel_fn;
static raed_setvel_fn setvel_fn;
static double linear_damping;

void raed_set_damping(uintptr_t update, uintptr_t getvel, uintptr_t setvel, double damping)
{
    update_fn = (raed_update_fn)update;
    getvel_fn = (raed_getvel_fn)getvel;
    setvel_fn = (raed_setvel_fn)setvel;
    linear_damping = damping;
}

void raed_damped_velocity(void *body, raed_vect gravity, double damping, double dt)
{
    (void)damping;
    update_fn(body, gravity, 1.0, dt);
    raed_vect v = getvel_fn(body);
    double factor = 1.0 / (1.0 + linear_damping * dt);
    v.x = v.x * factor;
    v.y = v.y * factor;
    setvel_fn(body, v);
}

/* raed_ros.cell.camera._thin, operation for operation (sequential sum of
   hypot(), floor of distance / spacing): indices of the points of an (n, 2)
   path where it has moved one more spacing; the first and last always. */
int raed_thin(const double *xy, int n, double spacing, int *keep)
{
    int count = 0;
    int still = 1;
    for (int i = 1; i < n && still; i++) {
        still = xy[2 * i] == xy[0] && xy[2 * i + 1] == xy[1];
    }
    keep[count++] = 0;
    if (n < 3 || still) {
        return count;
    }
    double travelled = 0.0, last_bin = 0.0;
    for (int i = 1; i < n; i++) {
        travelled += hypot(xy[2 * i] - xy[2 * i - 2], xy[2 * i + 1] - xy[2 * i - 1]);
        double bin = floor(travelled / spacing);
        if (bin != last_bin || i == n - 1) {
            keep[count++] = i;
        }
        last_bin = bin;
    }
    return count;
}
"""
_loaded = {}


def _cache_dir():
    root = os.environ.get('RAED_NATIVE_CACHE') or os.path.join(
        os.path.expanduser('~'), '.cache', 'raed_ros')
    tag = hashlib.sha256((CDEF + SOURCE + sys.version + sysconfig.get_platform())
                         .encode()).hexdigest()[:16]
    return pathlib.Path(root) / f'native-{tag}'


def _library(directory):
    found = sorted(directory.glob(f'{MODULE}*.so'))
    return found[0] if found else None


def _build(directory):
    import cffi
    directory.parent.mkdir(parents=True, exist_ok=True)
    work = pathlib.Path(tempfile.mkdtemp(prefix='build-', dir=directory.parent))
    try:
        ffi = cffi.FFI()
        ffi.cdef(CDEF)
        # No fused multiply-adds: the same IEEE operations as the Python fallback.
        ffi.set_source(MODULE, SOURCE, extra_compile_args=['-O2', '-ffp-contract=off'],
                       libraries=['m'])
        built = pathlib.Path(ffi.compile(tmpdir=str(work), verbose=False))
        staging = work / 'out'
        staging.mkdir()
        shutil.move(str(built), str(staging / built.name))
        try:
            os.replace(staging, directory)
        except OSError:
            if _library(directory) is None:   # lost a race and the winner failed
                raise
    finally:
        shutil.rmtree(work, ignore_errors=True)


def load():
    """Return the compiled module (``.ffi``, ``.lib``), building it once; None if impossible."""
    if 'module' in _loaded:
        return _loaded['module']
    module = None
    if os.environ.get('RAED_NATIVE', '1') != '0':
        try:
            directory = _cache_dir()
            if _library(directory) is None:
                _build(directory)
            spec = importlib.util.spec_from_file_location(MODULE, _library(directory))
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
        except Exception:  # noqa: B902 - no compiler, no headers, read-only home: fall back
            module = None
    _loaded['module'] = module
    return module
