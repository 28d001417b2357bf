/*
 * native_hostile.c -- a small FMI 2.0 harness for the native FMUs: what a hostile master does
 * that the project's C host (torsionchain/hosts/c/fmi2_host.c) has no mode for.
 *
 * Build:  cc [-fsanitize=...] -I FMPY/c-code -o native_hostile native_hostile.c -ldl
 * Usage:  native_hostile MODE SO MODEL_IDENTIFIER GUID [--set VR=V] [--in VR=V] [--din VR=V]
 *                        [--out VR,...] [--step H] [--entry K] [--value V]
 *
 * Modes (one line per fact on stdout, "KEY value ..."; exit 0 unless the harness itself failed):
 *   status     a good step, then Discards (h = -1, a NaN input, a wrong communication point, one
 *              step of --step H): after each, the statuses and values of fmi2GetStatus
 *              (fmi2DoStepStatus), fmi2GetBooleanStatus(fmi2Terminated) and
 *              fmi2GetRealStatus(fmi2LastSuccessfulTime); then a good step again
 *   badentry   serialize a state after 3 steps, write --value V into state entry --entry K, make
 *              the checksum match again, offer the bytes to fmi2DeSerializeFMUstate and print its
 *              status (the untouched bytes first, as a control)
 *   cross      instance A (with --set/--in) takes 5 steps, fmi2GetFMUstate; instance B (start
 *              values) takes 2 steps, then fmi2SetFMUstate with A's state; both take 5 more steps
 *              and print their time and --out outputs (%.17g); then B's fmi2FreeFMUstate of A's
 *              state, A freed, B's fmi2SetFMUstate of the freed handle, and one more step of B
 *   longstep   one step of --step H from the initial state (inputs --in, their derivatives --din
 *              through fmi2SetRealInputDerivatives); prints the outputs before, the status, the
 *              outputs after
 * Statuses are printed as numbers (0 OK .. 4 Fatal).  Log messages go to stderr.
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAXV 64

static struct {
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInit;
    fmi2ExitInitializationModeTYPE *ExitInit;
    fmi2SetRealTYPE *SetReal;
    fmi2GetRealTYPE *GetReal;
    fmi2DoStepTYPE *DoStep;
    fmi2GetStatusTYPE *GetStatus;
    fmi2GetRealStatusTYPE *GetRealStatus;
    fmi2GetBooleanStatusTYPE *GetBooleanStatus;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SetRealInputDerivativesTYPE *SetDerivatives;
    fmi2SerializedFMUstateSizeTYPE *SerializedSize;
    fmi2SerializeFMUstateTYPE *Serialize;
    fmi2DeSerializeFMUstateTYPE *DeSerialize;
} F;

static struct {
    const char *guid;
    int nset, nin, ndin, nout, entry;
    fmi2ValueReference set_vr[MAXV], in_vr[MAXV], din_vr[MAXV], out_vr[MAXV];
    double set_v[MAXV], in_v[MAXV], din_v[MAXV], step, value;
} O;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    (void)env;
    fprintf(stderr, "[%s] %d %s: %s\n", name ? name : "?", (int)status, category ? category : "?",
            message ? message : "");
}

static const fmi2CallbackFunctions CB = {logger, calloc, free, NULL, NULL};

static void *sym(void *lib, const char *name)
{
    void *p = dlsym(lib, name);
    if (!p) { fprintf(stderr, "missing symbol %s\n", name); exit(1); }
    return p;
}

static void load(const char *so)
{
    void *lib = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); exit(1); }
    F.Instantiate = (fmi2InstantiateTYPE *)sym(lib, "fmi2Instantiate");
    F.FreeInstance = (fmi2FreeInstanceTYPE *)sym(lib, "fmi2FreeInstance");
    F.SetupExperiment = (fmi2SetupExperimentTYPE *)sym(lib, "fmi2SetupExperiment");
    F.EnterInit = (fmi2EnterInitializationModeTYPE *)sym(lib, "fmi2EnterInitializationMode");
    F.ExitInit = (fmi2ExitInitializationModeTYPE *)sym(lib, "fmi2ExitInitializationMode");
    F.SetReal = (fmi2SetRealTYPE *)sym(lib, "fmi2SetReal");
    F.GetReal = (fmi2GetRealTYPE *)sym(lib, "fmi2GetReal");
    F.DoStep = (fmi2DoStepTYPE *)sym(lib, "fmi2DoStep");
    F.GetStatus = (fmi2GetStatusTYPE *)sym(lib, "fmi2GetStatus");
    F.GetRealStatus = (fmi2GetRealStatusTYPE *)sym(lib, "fmi2GetRealStatus");
    F.GetBooleanStatus = (fmi2GetBooleanStatusTYPE *)sym(lib, "fmi2GetBooleanStatus");
    F.GetFMUstate = (fmi2GetFMUstateTYPE *)sym(lib, "fmi2GetFMUstate");
    F.SetFMUstate = (fmi2SetFMUstateTYPE *)sym(lib, "fmi2SetFMUstate");
    F.FreeFMUstate = (fmi2FreeFMUstateTYPE *)sym(lib, "fmi2FreeFMUstate");
    F.SetDerivatives = (fmi2SetRealInputDerivativesTYPE *)sym(lib, "fmi2SetRealInputDerivatives");
    F.SerializedSize = (fmi2SerializedFMUstateSizeTYPE *)sym(lib, "fmi2SerializedFMUstateSize");
    F.Serialize = (fmi2SerializeFMUstateTYPE *)sym(lib, "fmi2SerializeFMUstate");
    F.DeSerialize = (fmi2DeSerializeFMUstateTYPE *)sym(lib, "fmi2DeSerializeFMUstate");
}

static void die_if(int bad, const char *what)
{
    if (bad) { fprintf(stderr, "harness: %s failed\n", what); exit(1); }
}

/* instantiate, set the --set values (with_sets) and the --in inputs, initialize at t = 0 */
static fmi2Component start(const char *name, int with_sets)
{
    fmi2Component c = F.Instantiate(name, fmi2CoSimulation, O.guid, "file:///nonexistent", &CB, fmi2False,
                                    fmi2True);
    die_if(!c, "fmi2Instantiate");
    die_if(F.SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK, "fmi2SetupExperiment");
    if (with_sets && O.nset) die_if(F.SetReal(c, O.set_vr, (size_t)O.nset, O.set_v) != fmi2OK, "set");
    if (with_sets && O.nin) die_if(F.SetReal(c, O.in_vr, (size_t)O.nin, O.in_v) != fmi2OK, "inputs");
    die_if(F.EnterInit(c) != fmi2OK, "fmi2EnterInitializationMode");
    die_if(F.ExitInit(c) != fmi2OK, "fmi2ExitInitializationMode");
    return c;
}

static void print_outputs(const char *key, fmi2Component c, double t)
{
    double v[MAXV];
    int i;
    die_if(F.GetReal(c, O.out_vr, (size_t)O.nout, v) != fmi2OK, "fmi2GetReal");
    printf("%s %.17g", key, t);
    for (i = 0; i < O.nout; i++) printf(" %.17g", v[i]);
    printf("\n");
}

static void print_status(const char *key, fmi2Component c)
{
    fmi2Status s0 = fmi2Fatal, v0 = fmi2Fatal, s1, s2;
    fmi2Boolean term = 7;
    double last = NAN;
    s0 = F.GetStatus(c, fmi2DoStepStatus, &v0);
    s1 = F.GetBooleanStatus(c, fmi2Terminated, &term);
    s2 = F.GetRealStatus(c, fmi2LastSuccessfulTime, &last);
    printf("%s dostep %d %d terminated %d %d last %d %.17g\n", key, (int)s0, (int)v0, (int)s1, (int)term,
           (int)s2, last);
}

static int mode_status(void)
{
    fmi2Component c = start("status", 1);
    double nan_in = NAN, dt = 1e-3;
    int i;
    for (i = 0; i < 3; i++) printf("good %d\n", (int)F.DoStep(c, i * dt, dt, fmi2True));
    print_status("after_good", c);
    printf("discard_negative %d\n", (int)F.DoStep(c, 3 * dt, -1.0, fmi2True));
    print_status("after_negative", c);
    printf("discard_point %d\n", (int)F.DoStep(c, 1.0, dt, fmi2True));
    print_status("after_point", c);
    if (O.nin) {
        die_if(F.SetReal(c, O.in_vr, 1, &nan_in) > fmi2Warning, "NaN input");
        printf("discard_nan %d\n", (int)F.DoStep(c, 3 * dt, dt, fmi2True));
        print_status("after_nan", c);
        die_if(F.SetReal(c, O.in_vr, 1, O.in_v) != fmi2OK, "input");
    }
    if (O.step > 0) {
        printf("long %d\n", (int)F.DoStep(c, 3 * dt, O.step, fmi2True));
        print_status("after_long", c);
    }
    printf("retry %d\n", (int)F.DoStep(c, 3 * dt, dt, fmi2True));
    print_status("after_retry", c);
    F.FreeInstance(c);
    return 0;
}

static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t h = 1469598103934665603ULL;
    size_t i;
    for (i = 0; i < n; i++) { h ^= p[i]; h *= 1099511628211ULL; }
    return h;
}

/* the serialization layout of fmi2_common.c: 24 header bytes, 7 int32 counts (n_vars third,
   n_state fourth), start time, time, values, input derivatives, the state vector, ... checksum */
static int mode_badentry(void)
{
    fmi2Component c = start("badentry", 1);
    fmi2FMUstate s = NULL, back = NULL;
    size_t size = 0, off;
    int32_t ints[7];
    unsigned char *b;
    uint64_t h;
    int i;
    for (i = 0; i < 3; i++) die_if(F.DoStep(c, i * 1e-3, 1e-3, fmi2True) != fmi2OK, "fmi2DoStep");
    die_if(F.GetFMUstate(c, &s) != fmi2OK, "fmi2GetFMUstate");
    die_if(F.SerializedSize(c, s, &size) != fmi2OK, "fmi2SerializedFMUstateSize");
    b = (unsigned char *)malloc(size);
    die_if(!b, "malloc");
    die_if(F.Serialize(c, s, (fmi2Byte *)b, size) != fmi2OK, "fmi2SerializeFMUstate");
    memcpy(ints, b + 24, sizeof ints);
    printf("n_state %d\n", (int)ints[3]);
    printf("control %d\n", (int)F.DeSerialize(c, (const fmi2Byte *)b, size, &back));
    die_if(O.entry < 0 || O.entry >= ints[3], "--entry out of range");
    off = 24 + sizeof ints + 16 + 2 * (size_t)ints[2] * 8 + (size_t)O.entry * 8;
    memcpy(b + off, &O.value, 8);
    h = fnv1a(b, size - 8);
    memcpy(b + size - 8, &h, 8);
    printf("crafted %d\n", (int)F.DeSerialize(c, (const fmi2Byte *)b, size, &back));
    free(b);
    F.FreeInstance(c);
    return 0;
}

static int mode_cross(void)
{
    fmi2Component a = start("A", 1), b = start("B", 0);
    fmi2FMUstate sa = NULL, keep;
    double dt = 1e-3;
    int i;
    for (i = 0; i < 5; i++) die_if(F.DoStep(a, i * dt, dt, fmi2True) != fmi2OK, "A step");
    for (i = 0; i < 2; i++) die_if(F.DoStep(b, i * dt, dt, fmi2True) != fmi2OK, "B step");
    die_if(F.GetFMUstate(a, &sa) != fmi2OK, "A fmi2GetFMUstate");
    printf("set_other %d\n", (int)F.SetFMUstate(b, sa));
    for (i = 5; i < 10; i++) {
        printf("stepA %d\n", (int)F.DoStep(a, i * dt, dt, fmi2True));
        printf("stepB %d\n", (int)F.DoStep(b, i * dt, dt, fmi2True));
        print_outputs("A", a, (i + 1) * dt);
        print_outputs("B", b, (i + 1) * dt);
    }
    keep = sa;
    printf("free_by_other %d %d\n", (int)F.FreeFMUstate(b, &keep), keep == sa);
    F.FreeInstance(a);
    printf("set_freed %d\n", (int)F.SetFMUstate(b, sa));
    printf("stepB_after %d\n", (int)F.DoStep(b, 10 * dt, dt, fmi2True));
    F.FreeInstance(b);
    return 0;
}

static int mode_longstep(void)
{
    fmi2Component c = start("longstep", 1);
    fmi2Integer order[MAXV];
    int i;
    for (i = 0; i < O.ndin; i++) order[i] = 1;
    if (O.ndin) die_if(F.SetDerivatives(c, O.din_vr, (size_t)O.ndin, order, O.din_v) != fmi2OK, "derivatives");
    print_outputs("out0", c, 0.0);
    printf("status %d\n", (int)F.DoStep(c, 0.0, O.step, fmi2True));
    print_outputs("out", c, O.step);
    F.FreeInstance(c);
    return 0;
}

static void pair(const char *arg, fmi2ValueReference *vr, double *v, int *n)
{
    char *eq;
    die_if(*n >= MAXV, "too many values");
    eq = strchr(arg, '=');
    die_if(!eq, "VR=VALUE");
    vr[*n] = (fmi2ValueReference)strtoul(arg, NULL, 10);
    v[*n] = strtod(eq + 1, NULL);
    (*n)++;
}

int main(int argc, char **argv)
{
    const char *mode;
    int i;
    if (argc < 5) {
        fprintf(stderr, "usage: native_hostile MODE SO MODEL_IDENTIFIER GUID [options]\n");
        return 1;
    }
    mode = argv[1];
    load(argv[2]);
    O.guid = argv[4];
    O.entry = -1;
    for (i = 5; i + 1 < argc; i += 2) {
        if (!strcmp(argv[i], "--set")) pair(argv[i + 1], O.set_vr, O.set_v, &O.nset);
        else if (!strcmp(argv[i], "--in")) pair(argv[i + 1], O.in_vr, O.in_v, &O.nin);
        else if (!strcmp(argv[i], "--din")) pair(argv[i + 1], O.din_vr, O.din_v, &O.ndin);
        else if (!strcmp(argv[i], "--step")) O.step = strtod(argv[i + 1], NULL);
        else if (!strcmp(argv[i], "--entry")) O.entry = atoi(argv[i + 1]);
        else if (!strcmp(argv[i], "--value")) O.value = strtod(argv[i + 1], NULL);
        else if (!strcmp(argv[i], "--out")) {
            char *p = argv[i + 1];
            while (*p && O.nout < MAXV) {
                O.out_vr[O.nout++] = (fmi2ValueReference)strtoul(p, &p, 10);
                if (*p == ',') p++;
            }
        } else {
            fprintf(stderr, "unknown option %s\n", argv[i]);
            return 1;
        }
    }
    if (!strcmp(mode, "status")) return mode_status();
    if (!strcmp(mode, "badentry")) return mode_badentry();
    if (!strcmp(mode, "cross")) return mode_cross();
    if (!strcmp(mode, "longstep")) return mode_longstep();
    fprintf(stderr, "unknown mode %s\n", mode);
    return 1;
}
