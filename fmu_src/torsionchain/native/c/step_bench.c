/*
 * step_bench.c -- the cost of one Co-Simulation step through the FMI 2.0 C API (not part of an FMU).
 *
 * Usage: step_bench FMU_DIR MODEL_IDENTIFIER GUID N_STEPS STEP IN_VRS OUT_VRS [REPEATS]
 *   IN_VRS, OUT_VRS: comma-separated value references ("-" for none).
 * Per step: fmi2SetReal of the inputs (values that change every step), fmi2DoStep, fmi2GetReal of
 * the outputs.  Prints "ns_per_step <best of REPEATS>" and ends with _exit (a pythonfmu FMU can
 * abort in a normal exit).  Build: cc -O2 -o step_bench step_bench.c -ldl
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st, fmi2String cat,
                   fmi2String msg, ...)
{
    (void)env; (void)name; (void)cat;
    if (st >= fmi2Error) fprintf(stderr, "[fmu %d] %s\n", (int)st, msg);
}

static int parse_vrs(const char *s, fmi2ValueReference *vr, int max)
{
    int n = 0;
    char *copy, *tok, *save = NULL;
    if (!strcmp(s, "-")) return 0;
    copy = strdup(s);
    for (tok = strtok_r(copy, ",", &save); tok && n < max; tok = strtok_r(NULL, ",", &save))
        vr[n++] = (fmi2ValueReference)strtoul(tok, NULL, 10);
    free(copy);
    return n;
}

#define SYM(T, name) T *name = (T *)dlsym(lib, #name); if (!name) { fprintf(stderr, "no %s\n", #name); _exit(1); }

int main(int argc, char **argv)
{
    char path[4096];
    void *lib;
    fmi2ValueReference in_vr[64], out_vr[256];
    double in[64], out[256], step, best = 1e300, sink = 0.0;
    long n, k;
    int nin, nout, rep, repeats = argc > 8 ? atoi(argv[8]) : 3, i;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    if (argc < 8) { fprintf(stderr, "usage: see step_bench.c\n"); return 1; }
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); _exit(1); }
    {
        SYM(fmi2InstantiateTYPE, fmi2Instantiate)
        SYM(fmi2SetupExperimentTYPE, fmi2SetupExperiment)
        SYM(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode)
        SYM(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode)
        SYM(fmi2SetRealTYPE, fmi2SetReal)
        SYM(fmi2GetRealTYPE, fmi2GetReal)
        SYM(fmi2DoStepTYPE, fmi2DoStep)
        SYM(fmi2FreeInstanceTYPE, fmi2FreeInstance)
        n = atol(argv[4]);
        step = atof(argv[5]);
        nin = parse_vrs(argv[6], in_vr, 64);
        nout = parse_vrs(argv[7], out_vr, 256);
        for (rep = 0; rep < repeats; rep++) {
            struct timespec t0, t1;
            double t = 0.0, ns;
            char uri[4200];
            fmi2Component c;
            snprintf(uri, sizeof uri, "file://%s/resources", argv[1]);
            c = fmi2Instantiate("bench", fmi2CoSimulation, argv[3], uri, &cb, fmi2False, fmi2False);
            if (!c) { fprintf(stderr, "instantiate failed\n"); _exit(2); }
            if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning ||
                fmi2EnterInitializationMode(c) > fmi2Warning || fmi2ExitInitializationMode(c) > fmi2Warning) {
                fprintf(stderr, "initialization failed\n"); _exit(2);
            }
            clock_gettime(CLOCK_MONOTONIC, &t0);
            for (k = 0; k < n; k++) {
                for (i = 0; i < nin; i++) in[i] = 1.0 + 1e-3 * (double)((k + i) & 7);
                if (nin && fmi2SetReal(c, in_vr, (size_t)nin, in) > fmi2Warning) _exit(2);
                if (fmi2DoStep(c, t, step, fmi2True) > fmi2Warning) { fprintf(stderr, "step failed\n"); _exit(2); }
                t = (double)(k + 1) * step;
                if (nout && fmi2GetReal(c, out_vr, (size_t)nout, out) > fmi2Warning) _exit(2);
                sink += out[0];
            }
            clock_gettime(CLOCK_MONOTONIC, &t1);
            ns = ((double)(t1.tv_sec - t0.tv_sec) * 1e9 + (double)(t1.tv_nsec - t0.tv_nsec)) / (double)n;
            if (ns < best) best = ns;
            fmi2FreeInstance(c);
        }
    }
    printf("ns_per_step %.3f\nsink %g\n", best, sink);
    fflush(stdout);
    _exit(0);
}
