/*
 * registry_threads.c -- THREADS threads each run CYCLES instance lifecycles of one FMU at once
 * (instantiate, initialize, one step, get and free an FMU state, free), so the FMU's registry of
 * live instances and states is changed from all of them together.  Without its lock, inserts and
 * removals race: an instance drops out of the list (its later calls are refused with fmi2Error) or
 * the list is corrupted (a crash).
 *
 * Build:  gcc -O2 -o registry_threads registry_threads.c -ldl -lpthread
 *         x86_64-w64-mingw32-gcc -O2 -o registry_threads.exe registry_threads.c   (run under wine)
 * Usage:  registry_threads LIBRARY GUID THREADS CYCLES
 * Prints: "cycles=<done> failures=<calls not fmi2OK>"; exit status 0 when there were none.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#if defined(_WIN32)
#include <windows.h>
#else
#include <dlfcn.h>
#include <pthread.h>
#endif

typedef void *Comp;
typedef struct {
    void (*logger)(void *, const char *, int, const char *, const char *, ...);
    void *(*alloc)(size_t, size_t);
    void (*free)(void *);
    void *step_finished;
    void *env;
} Callbacks;

static Comp (*Instantiate)(const char *, int, const char *, const char *, const Callbacks *, int, int);
static void (*FreeInstance)(Comp);
static int (*SetupExperiment)(Comp, int, double, double, int, double);
static int (*EnterInit)(Comp), (*ExitInit)(Comp);
static int (*DoStep)(Comp, double, double, int);
static int (*GetState)(Comp, void **), (*FreeState)(Comp, void **);
static const char *guid;
static int cycles;

static void quiet(void *e, const char *n, int s, const char *c, const char *m, ...)
{
    (void)e; (void)n; (void)s; (void)c; (void)m;
}

static void *symbol(void *lib, const char *name)
{
    void *p;
#if defined(_WIN32)
    FARPROC f = GetProcAddress((HMODULE)lib, name);
    memcpy(&p, &f, sizeof p);
#else
    p = dlsym(lib, name);
#endif
    if (!p) { fprintf(stderr, "no symbol %s\n", name); exit(1); }
    return p;
}

static long worker(int id)
{
    Callbacks cb = {quiet, calloc, free, NULL, NULL};
    char name[32];
    long failures = 0;
    int i;
    snprintf(name, sizeof name, "t%d", id);
    for (i = 0; i < cycles; i++) {
        void *st = NULL;
        Comp c = Instantiate(name, 1 /* fmi2CoSimulation */, guid, "", &cb, 0, 0);
        if (!c) { failures++; continue; }
        failures += SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) != 0;
        failures += EnterInit(c) != 0;
        failures += ExitInit(c) != 0;
        failures += DoStep(c, 0.0, 1e-3, 1) != 0;
        failures += GetState(c, &st) != 0;
        failures += FreeState(c, &st) != 0;
        FreeInstance(c);
    }
    return failures;
}

#if defined(_WIN32)
static long results[64];
static DWORD WINAPI run(LPVOID arg) { int id = (int)(INT_PTR)arg; results[id] = worker(id); return 0; }
#else
static long results[64];
static void *run(void *arg) { int id = (int)(size_t)arg; results[id] = worker(id); return NULL; }
#endif

int main(int argc, char **argv)
{
    void *lib;
    int n, k;
    long failures = 0;
    if (argc != 5) { fprintf(stderr, "usage: %s LIBRARY GUID THREADS CYCLES\n", argv[0]); return 1; }
    guid = argv[2];
    n = atoi(argv[3]);
    cycles = atoi(argv[4]);
    if (n < 1 || n > 64) { fprintf(stderr, "THREADS must be 1..64\n"); return 1; }
#if defined(_WIN32)
    lib = (void *)LoadLibraryA(argv[1]);
#else
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
#endif
    if (!lib) { fprintf(stderr, "cannot load %s\n", argv[1]); return 1; }
    *(void **)&Instantiate = symbol(lib, "fmi2Instantiate");
    *(void **)&FreeInstance = symbol(lib, "fmi2FreeInstance");
    *(void **)&SetupExperiment = symbol(lib, "fmi2SetupExperiment");
    *(void **)&EnterInit = symbol(lib, "fmi2EnterInitializationMode");
    *(void **)&ExitInit = symbol(lib, "fmi2ExitInitializationMode");
    *(void **)&DoStep = symbol(lib, "fmi2DoStep");
    *(void **)&GetState = symbol(lib, "fmi2GetFMUstate");
    *(void **)&FreeState = symbol(lib, "fmi2FreeFMUstate");
    {
#if defined(_WIN32)
        HANDLE t[64];
        for (k = 0; k < n; k++) t[k] = CreateThread(NULL, 0, run, (LPVOID)(INT_PTR)k, 0, NULL);
        WaitForMultipleObjects((DWORD)n, t, TRUE, INFINITE);
#else
        pthread_t t[64];
        for (k = 0; k < n; k++) pthread_create(&t[k], NULL, run, (void *)(size_t)k);
        for (k = 0; k < n; k++) pthread_join(t[k], NULL);
#endif
    }
    for (k = 0; k < n; k++) failures += results[k];
    printf("cycles=%ld failures=%ld\n", (long)n * cycles, failures);
    fflush(stdout);
    return failures ? 3 : 0;
}
