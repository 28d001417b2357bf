/*
 * links_bench.c -- the cost of a gear-train FMU with links over a long run, second by second of
 * simulated time (not part of an FMU; torsionchain.bench.nonlinear runs it).
 *
 * Usage: links_bench FMU_DIR MODEL_IDENTIFIER GUID T_END STEPS PARAMS DRIVE_VR AMP PERIOD LOGGING
 *   STEPS: comma-separated step sizes taken in turn ("0.001" or "0.001,0.002,0.003");
 *   PARAMS: comma-separated VR=VALUE start values; DRIVE_VR: the input set before each step to
 *   +AMP or -AMP, the sign reversing every PERIOD s; LOGGING 1: logging on, the logged events
 *   counted (not timed: the timing runs use 0).
 * Prints one line per simulated second: "second K wall_s W cpu_s C steps N events E" (W the wall
 * time and C this thread's CPU time spent in fmi2DoStep: on a shared machine C leaves out the time
 * other processes held the core), then "done".
 * Ends with _exit (as step_bench.c).  Build: cc -O2 -o links_bench links_bench.c -ldl
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "fmi2Functions.h"

static long n_events;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st, fmi2String cat,
                   fmi2String msg, ...)
{
    (void)env; (void)name; (void)cat;
    if (st >= fmi2Error) fprintf(stderr, "[fmu %d] %s\n", (int)st, msg);
    else if (strstr(msg, "): t = ") && !strstr(msg, "chattering")) n_events++;
}

static double clock_s(clockid_t id)
{
    struct timespec t;
    clock_gettime(id, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

#define SYM(T, name) T *name = (T *)dlsym(lib, #name); if (!name) { fprintf(stderr, "no %s\n", #name); _exit(1); }

int main(int argc, char **argv)
{
    char path[4096], uri[4200], *copy, *tok, *save = NULL;
    void *lib;
    double steps[16], t = 0.0, t_end, amp, period, sec_wall = 0.0, sec_cpu = 0.0;
    int n_steps = 0, k = 0, logging, second = 0;
    long sec_steps = 0, sec_events = 0;
    fmi2ValueReference drive;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c;
    if (argc < 11) { fprintf(stderr, "usage: see links_bench.c\n"); return 1; }
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); _exit(1); }
    t_end = atof(argv[4]);
    copy = strdup(argv[5]);
    for (tok = strtok_r(copy, ",", &save); tok && n_steps < 16; tok = strtok_r(NULL, ",", &save))
        steps[n_steps++] = atof(tok);
    drive = (fmi2ValueReference)strtoul(argv[7], NULL, 10);
    amp = atof(argv[8]);
    period = atof(argv[9]);
    logging = atoi(argv[10]);
    {
        SYM(fmi2InstantiateTYPE, fmi2Instantiate)
        SYM(fmi2SetupExperimentTYPE, fmi2SetupExperiment)
        SYM(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode)
        SYM(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode)
        SYM(fmi2SetRealTYPE, fmi2SetReal)
        SYM(fmi2DoStepTYPE, fmi2DoStep)
        SYM(fmi2FreeInstanceTYPE, fmi2FreeInstance)
        SYM(fmi2SetDebugLoggingTYPE, fmi2SetDebugLogging)
        snprintf(uri, sizeof uri, "file://%s/resources", argv[1]);
        c = fmi2Instantiate("bench", fmi2CoSimulation, argv[3], uri, &cb, fmi2False, logging ? fmi2True : fmi2False);
        if (!c) { fprintf(stderr, "instantiate failed\n"); _exit(2); }
        if (logging && fmi2SetDebugLogging(c, fmi2True, 0, NULL) > fmi2Warning) _exit(2);
        save = NULL;
        free(copy);
        copy = strdup(argv[6]);
        for (tok = strtok_r(copy, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(tok, NULL, 10);
            double v = atof(strchr(tok, '=') + 1);
            if (fmi2SetReal(c, &vr, 1, &v) > fmi2Warning) { fprintf(stderr, "set %u failed\n", vr); _exit(2); }
        }
        if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning ||
            fmi2EnterInitializationMode(c) > fmi2Warning || fmi2ExitInitializationMode(c) > fmi2Warning) {
            fprintf(stderr, "initialization failed\n"); _exit(2);
        }
        while (t < t_end - 1e-12) {
            double h = steps[k++ % n_steps], u = fmod(floor(t / period + 1e-9), 2.0) == 0.0 ? amp : -amp, t0, c0;
            long ev0 = n_events;
            if (fmi2SetReal(c, &drive, 1, &u) > fmi2Warning) _exit(2);
            t0 = clock_s(CLOCK_MONOTONIC);
            c0 = clock_s(CLOCK_THREAD_CPUTIME_ID);
            if (fmi2DoStep(c, t, h, fmi2True) > fmi2Warning) { fprintf(stderr, "step failed at t = %g\n", t); _exit(2); }
            sec_cpu += clock_s(CLOCK_THREAD_CPUTIME_ID) - c0;
            sec_wall += clock_s(CLOCK_MONOTONIC) - t0;
            sec_steps++;
            sec_events += n_events - ev0;
            t += h;
            if (floor(t + 1e-9) > second || t >= t_end - 1e-12) {
                printf("second %d wall_s %.9g cpu_s %.9g steps %ld events %ld\n", second, sec_wall, sec_cpu, sec_steps,
                       sec_events);
                second = (int)floor(t + 1e-9);
                sec_wall = sec_cpu = 0.0;
                sec_steps = sec_events = 0;
            }
        }
        fmi2FreeInstance(c);
    }
    printf("done\n");
    fflush(stdout);
    _exit(0);
}
