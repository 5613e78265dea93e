/* A Python-free FMU driver for valgrind (fmus/MEASUREMENTS.md): loads an unzipped FMU binary with
 * dlopen and runs its Model Exchange or Co-Simulation interface, FMI 2.0 or 3.0:
 *
 *     fmu_driver SO FMI(2|3) KIND(me|cs) TOKEN NVR NX H STEPS
 *
 * NVR: number of value references (every variable is read after each step), NX: continuous
 * states, H: step [s]. ME: explicit Euler with step H (tiny for the stiff loaders; the point is
 * to exercise the calls), time events handled in Event Mode; CS: doStep(H). Both: an FMU state
 * snapshot halfway, restored at the end, one directional derivative, a call with an invalid value
 * reference (must fail), the instance twice in a row. Exit status 0 when every call behaved.
 * With FMU_DRIVER_TRACE set, the first instance prints time and every value after each step, one
 * line each, as %.17g (tests/test_fmi_windows.py compares the Windows build's with the Linux one's).
 * Build: gcc -I hydroflex/fmi/c fmus/tools/fmu_driver.c -o fmu_driver -ldl   (the FMI 2.0 and 3.0 headers)
 * Windows (loads the DLL with LoadLibrary):
 *        x86_64-w64-mingw32-gcc -I hydroflex/fmi/c fmus/tools/fmu_driver.c -o fmu_driver.exe -static-libgcc
 * SPDX-License-Identifier: MIT
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi3Functions.h"

#ifdef _WIN32
#include <windows.h>
typedef HMODULE Library;
static Library lib_open(const char* path) { return LoadLibraryA(path); }
static void* lib_sym(Library lib, const char* name) { return (void*)GetProcAddress(lib, name); }
static void lib_close(Library lib) { FreeLibrary(lib); }
static void lib_error(const char* path) { fprintf(stderr, "LoadLibrary %s failed: error %lu\n", path, GetLastError()); }
#else
#include <dlfcn.h>
typedef void* Library;
static Library lib_open(const char* path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void* lib_sym(Library lib, const char* name) { return dlsym(lib, name); }
static void lib_close(Library lib) { dlclose(lib); }
static void lib_error(const char* path) { (void)path; fprintf(stderr, "%s\n", dlerror()); }
#endif

#define SYM(lib, name) name##TYPE* name = (name##TYPE*)lib_sym(lib, #name); if (!name) { fprintf(stderr, "no %s\n", #name); return 2; }
#define CHECK(call) do { if ((call) != 0) { fprintf(stderr, "%s failed (line %d)\n", #call, __LINE__); return 3; } } while (0)

/* errors are expected once per instance (the invalid value reference): print with FMU_DRIVER_VERBOSE */
static void logger2(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e; (void)n; (void)c;
    if (s > fmi2Warning && getenv("FMU_DRIVER_VERBOSE")) fprintf(stderr, "log: %s\n", m);
}
static void logger3(fmi3InstanceEnvironment e, fmi3Status s, fmi3String c, fmi3String m) {
    (void)e; (void)c;
    if (s > fmi3Warning && getenv("FMU_DRIVER_VERBOSE")) fprintf(stderr, "log: %s\n", m);
}

/* one line of the trace: time and the values */
static void trace(int on, double t, const double* v, int nvr) {
    if (!on) return;
    printf("%.17g", t);
    for (int i = 0; i < nvr; i++) printf(" %.17g", v[i]);
    printf("\n");
}

static int run2(Library lib, int cs, const char* token, int nvr, int nx, double h, int steps) {
    SYM(lib, fmi2Instantiate) SYM(lib, fmi2SetupExperiment) SYM(lib, fmi2EnterInitializationMode)
    SYM(lib, fmi2ExitInitializationMode) SYM(lib, fmi2DoStep) SYM(lib, fmi2GetReal) SYM(lib, fmi2GetFMUstate)
    SYM(lib, fmi2SetFMUstate) SYM(lib, fmi2FreeFMUstate) SYM(lib, fmi2FreeInstance) SYM(lib, fmi2Terminate)
    SYM(lib, fmi2NewDiscreteStates) SYM(lib, fmi2EnterContinuousTimeMode) SYM(lib, fmi2EnterEventMode)
    SYM(lib, fmi2GetDerivatives) SYM(lib, fmi2GetContinuousStates) SYM(lib, fmi2SetContinuousStates)
    SYM(lib, fmi2SetTime) SYM(lib, fmi2CompletedIntegratorStep) SYM(lib, fmi2GetDirectionalDerivative)
    fmi2CallbackFunctions cb = {logger2, calloc, free, NULL, NULL};
    double* v = calloc(nvr, sizeof(double));
    double* x = calloc(nx ? nx : 1, sizeof(double));
    double* dx = calloc(nx ? nx : 1, sizeof(double));
    fmi2ValueReference* vr = calloc(nvr, sizeof(fmi2ValueReference));
    for (int i = 0; i < nvr; i++) vr[i] = (fmi2ValueReference)i;
    fmi2ValueReference bad = (fmi2ValueReference)nvr;
    for (int rep = 0; rep < 2; rep++) {
        fmi2Component c = fmi2Instantiate("driver", cs ? fmi2CoSimulation : fmi2ModelExchange, token, "", &cb, 0, 0);
        if (!c) return 4;
        CHECK(fmi2SetupExperiment(c, 0, 0, 0.0, 0, 0));
        CHECK(fmi2EnterInitializationMode(c));
        CHECK(fmi2ExitInitializationMode(c));
        fmi2FMUstate s = NULL;
        fmi2EventInfo info;
        double t = 0;
        if (!cs) {
            do CHECK(fmi2NewDiscreteStates(c, &info)); while (info.newDiscreteStatesNeeded);
            CHECK(fmi2EnterContinuousTimeMode(c));
        }
        for (int k = 0; k < steps; k++) {
            if (cs) {
                CHECK(fmi2DoStep(c, t, h, 1));
                t += h;
            } else {
                double tn = t + h;
                int event = info.nextEventTimeDefined && info.nextEventTime <= tn + 1e-12;
                if (event) tn = info.nextEventTime;
                CHECK(fmi2GetContinuousStates(c, x, nx));
                CHECK(fmi2GetDerivatives(c, dx, nx));
                for (int i = 0; i < nx; i++) x[i] += (tn - t) * dx[i];
                t = tn;
                CHECK(fmi2SetTime(c, t));
                CHECK(fmi2SetContinuousStates(c, x, nx));
                fmi2Boolean enter, term;
                CHECK(fmi2CompletedIntegratorStep(c, 1, &enter, &term));
                if (event) {
                    CHECK(fmi2EnterEventMode(c));
                    do CHECK(fmi2NewDiscreteStates(c, &info)); while (info.newDiscreteStatesNeeded);
                    CHECK(fmi2EnterContinuousTimeMode(c));
                }
            }
            CHECK(fmi2GetReal(c, vr, nvr, v));
            trace(rep == 0 && getenv("FMU_DRIVER_TRACE") != NULL, t, v, nvr);
            if (k == steps / 2) CHECK(fmi2GetFMUstate(c, &s));
        }
        if (fmi2GetReal(c, &bad, 1, v) != fmi2Error) return 5;
        if (nx > 0) {   /* d der(x_0) / d x_0 */
            fmi2ValueReference unknown = (fmi2ValueReference)(1 + nx), known = 1;
            double seed = 1, sens = 0;
            CHECK(fmi2GetDirectionalDerivative(c, &unknown, 1, &known, 1, &seed, &sens));
        }
        CHECK(fmi2SetFMUstate(c, s));
        CHECK(fmi2FreeFMUstate(c, &s));
        CHECK(fmi2GetReal(c, vr, nvr, v));
        CHECK(fmi2Terminate(c));
        fmi2FreeInstance(c);
    }
    printf("t = %.17g, v[1] = %.17g\n", steps * h, nvr > 1 ? v[1] : 0.0);
    free(v); free(x); free(dx); free(vr);
    return 0;
}

static int run3(Library lib, int cs, const char* token, int nvr, int nx, double h, int steps) {
    SYM(lib, fmi3InstantiateCoSimulation) SYM(lib, fmi3InstantiateModelExchange) SYM(lib, fmi3EnterInitializationMode)
    SYM(lib, fmi3ExitInitializationMode) SYM(lib, fmi3DoStep) SYM(lib, fmi3GetFloat64) SYM(lib, fmi3GetFMUState)
    SYM(lib, fmi3SetFMUState) SYM(lib, fmi3FreeFMUState) SYM(lib, fmi3FreeInstance) SYM(lib, fmi3Terminate)
    SYM(lib, fmi3UpdateDiscreteStates) SYM(lib, fmi3EnterContinuousTimeMode) SYM(lib, fmi3EnterEventMode)
    SYM(lib, fmi3GetContinuousStateDerivatives) SYM(lib, fmi3GetContinuousStates) SYM(lib, fmi3SetContinuousStates)
    SYM(lib, fmi3SetTime) SYM(lib, fmi3CompletedIntegratorStep) SYM(lib, fmi3GetDirectionalDerivative)
    double* v = calloc(nvr, sizeof(double));
    double* x = calloc(nx ? nx : 1, sizeof(double));
    double* dx = calloc(nx ? nx : 1, sizeof(double));
    fmi3ValueReference* vr = calloc(nvr, sizeof(fmi3ValueReference));
    for (int i = 0; i < nvr; i++) vr[i] = (fmi3ValueReference)i;
    fmi3ValueReference bad = (fmi3ValueReference)nvr;
    for (int rep = 0; rep < 2; rep++) {
        fmi3Instance c = cs ? fmi3InstantiateCoSimulation("driver", token, "", 0, 0, 0, 0, NULL, 0, NULL, logger3, NULL)
                            : fmi3InstantiateModelExchange("driver", token, "", 0, 0, NULL, logger3);
        if (!c) return 4;
        CHECK(fmi3EnterInitializationMode(c, 0, 0, 0.0, 0, 0));
        CHECK(fmi3ExitInitializationMode(c));
        fmi3FMUState s = NULL;
        fmi3Boolean need, term, nomc, valc, defined = 0;
        double t = 0, next = 0;
        if (!cs) {
            do CHECK(fmi3UpdateDiscreteStates(c, &need, &term, &nomc, &valc, &defined, &next)); while (need);
            CHECK(fmi3EnterContinuousTimeMode(c));
        }
        for (int k = 0; k < steps; k++) {
            if (cs) {
                fmi3Boolean ev, te, early;
                double last;
                CHECK(fmi3DoStep(c, t, h, 1, &ev, &te, &early, &last));
                t += h;
            } else {
                double tn = t + h;
                int event = defined && next <= tn + 1e-12;
                if (event) tn = next;
                CHECK(fmi3GetContinuousStates(c, x, nx));
                CHECK(fmi3GetContinuousStateDerivatives(c, dx, nx));
                for (int i = 0; i < nx; i++) x[i] += (tn - t) * dx[i];
                t = tn;
                CHECK(fmi3SetTime(c, t));
                CHECK(fmi3SetContinuousStates(c, x, nx));
                fmi3Boolean enter;
                CHECK(fmi3CompletedIntegratorStep(c, 1, &enter, &term));
                if (event) {
                    CHECK(fmi3EnterEventMode(c));
                    do CHECK(fmi3UpdateDiscreteStates(c, &need, &term, &nomc, &valc, &defined, &next)); while (need);
                    CHECK(fmi3EnterContinuousTimeMode(c));
                }
            }
            CHECK(fmi3GetFloat64(c, vr, nvr, v, nvr));
            trace(rep == 0 && getenv("FMU_DRIVER_TRACE") != NULL, t, v, nvr);
            if (k == steps / 2) CHECK(fmi3GetFMUState(c, &s));
        }
        if (fmi3GetFloat64(c, &bad, 1, v, 1) != fmi3Error) return 5;
        if (nx > 0) {
            fmi3ValueReference unknown = (fmi3ValueReference)(1 + nx), known = 1;
            double seed = 1, sens = 0;
            CHECK(fmi3GetDirectionalDerivative(c, &unknown, 1, &known, 1, &seed, 1, &sens, 1));
        }
        CHECK(fmi3SetFMUState(c, s));
        CHECK(fmi3FreeFMUState(c, &s));
        CHECK(fmi3GetFloat64(c, vr, nvr, v, nvr));
        CHECK(fmi3Terminate(c));
        fmi3FreeInstance(c);
    }
    printf("t = %.17g, v[1] = %.17g\n", steps * h, nvr > 1 ? v[1] : 0.0);
    free(v); free(x); free(dx); free(vr);
    return 0;
}

int main(int argc, char** argv) {
    if (argc != 9) {
        fprintf(stderr, "usage: %s SO FMI(2|3) KIND(me|cs) TOKEN NVR NX H STEPS\n", argv[0]);
        return 1;
    }
    Library lib = lib_open(argv[1]);
    if (!lib) {
        lib_error(argv[1]);
        return 2;
    }
    int cs = !strcmp(argv[3], "cs"), nvr = atoi(argv[5]), nx = atoi(argv[6]), steps = atoi(argv[8]);
    double h = atof(argv[7]);
    int rc = argv[2][0] == '3' ? run3(lib, cs, argv[4], nvr, nx, h, steps) : run2(lib, cs, argv[4], nvr, nx, h, steps);
    lib_close(lib);
    return rc;
}
