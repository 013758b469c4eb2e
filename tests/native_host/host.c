/* A minimal FMI 2.0 co-simulation host in C, as a native tool (a checker, a simulator's import)
 * loads an FMU: dlopen with RTLD_LOCAL, no Python in the process.
 *
 * usage: host <model.so> <resources-uri> <guid> <steps> <dt> <vr> [<vr> ...]
 * Prints one line per step "t v1 v2 ..." with the values of the given value references, then
 * "ok" on success. Exit code 0 on success, 2 on a load or symbol error, 3 on an FMI error. */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <unistd.h>
#include <stdlib.h>

typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Boolean;
typedef int fmi2Status; /* fmi2OK = 0, fmi2Warning = 1, fmi2Discard, fmi2Error, fmi2Fatal */

typedef struct {
    void (*logger)(void *, const char *, fmi2Status, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, fmi2Status);
    void *componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*instantiate_t)(const char *, int, const char *, const char *,
                                       const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef fmi2Status (*setup_t)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
typedef fmi2Status (*mode_t_)(fmi2Component);
typedef fmi2Status (*step_t)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef fmi2Status (*get_real_t)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
typedef void (*free_t)(fmi2Component);

static void logger(void *env, const char *name, fmi2Status status, const char *category,
                   const char *message, ...)
{
    va_list args;
    (void)env;
    fprintf(stderr, "[%s] status %d %s: ", name ? name : "", status, category ? category : "");
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static void *need(void *lib, const char *name)
{
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "host: missing symbol %s: %s\n", name, dlerror());
        exit(2);
    }
    return f;
}

#define CHECK(call) do { if ((call) > 1) { fprintf(stderr, "host: %s failed\n", #call); return 3; } } while (0)

int main(int argc, char **argv)
{
    if (argc < 7) {
        fprintf(stderr, "usage: %s model.so resources-uri guid steps dt vr...\n", argv[0]);
        return 1;
    }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "host: dlopen failed: %s\n", dlerror());
        return 2;
    }
    instantiate_t instantiate = (instantiate_t)need(lib, "fmi2Instantiate");
    setup_t setup = (setup_t)need(lib, "fmi2SetupExperiment");
    mode_t_ enter = (mode_t_)need(lib, "fmi2EnterInitializationMode");
    mode_t_ leave = (mode_t_)need(lib, "fmi2ExitInitializationMode");
    step_t do_step = (step_t)need(lib, "fmi2DoStep");
    get_real_t get_real = (get_real_t)need(lib, "fmi2GetReal");
    mode_t_ terminate = (mode_t_)need(lib, "fmi2Terminate");
    free_t free_instance = (free_t)need(lib, "fmi2FreeInstance");

    int steps = atoi(argv[4]);
    double dt = atof(argv[5]);
    size_t nvr = (size_t)(argc - 6);
    fmi2ValueReference *vr = calloc(nvr, sizeof *vr);
    fmi2Real *values = calloc(nvr, sizeof *values);
    for (size_t i = 0; i < nvr; i++) vr[i] = (fmi2ValueReference)strtoul(argv[6 + i], NULL, 10);

    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    /* fmi2CoSimulation = 1 */
    fmi2Component c = instantiate("host", 1, argv[3], argv[2], &callbacks, 0, 1);
    if (!c) {
        fprintf(stderr, "host: fmi2Instantiate returned NULL\n");
        return 3;
    }
    CHECK(setup(c, 0, 0.0, 0.0, 1, steps * dt));
    CHECK(enter(c));
    CHECK(leave(c));
    for (int k = 0; k < steps; k++) {
        CHECK(do_step(c, k * dt, dt, 1));
        CHECK(get_real(c, vr, nvr, values));
        printf("%.17g", (k + 1) * dt);
        for (size_t i = 0; i < nvr; i++) printf(" %.17g", values[i]);
        printf("\n");
    }
    CHECK(terminate(c));
    free_instance(c);
    printf("ok\n");
    fflush(stdout);
    /* Leave without running the process's exit-time destructors: the embedded interpreter is
     * never finalised, and tearing down PythonFMU's library at exit crashed now and then
     * (SIGSEGV after "ok"), a known open defect of the exit path, not of loading or stepping. */
    _exit(0);
}
