/*
 * fmi2_host.c -- a minimal, non-Python FMI 2.0 Co-Simulation host (C99).
 *
 * Build:  gcc -O2 -o fmi2_host fmi2_host.c -ldl
 *         x86_64-w64-mingw32-gcc -O2 -D__USE_MINGW_ANSI_STDIO=1 -o fmi2_host.exe fmi2_host.c
 *         (Windows: LoadLibrary instead of dlopen, binaries/win64/<id>.dll, the working set
 *         for VmRSS; runs under wine as on Windows)
 *
 * Usage:  fmi2_host FMU_DIR MODEL_IDENTIFIER GUID RESOURCE_URI [options]
 *
 *   FMU_DIR           an already extracted FMU (this program unzips nothing)
 *   MODEL_IDENTIFIER  loads FMU_DIR/binaries/linux64/MODEL_IDENTIFIER.so
 *                     (Windows: FMU_DIR/binaries/win64/MODEL_IDENTIFIER.dll)
 *   GUID              the guid attribute of modelDescription.xml
 *   RESOURCE_URI      file:///.../resources
 *
 * Options
 *   --stop T          stop time (required)
 *   --step H          communication step size (required, > 0)
 *   --start T         start time (default 0)
 *   --set VR=VALUE    real set once, before fmi2EnterInitializationMode
 *                     (parameters), repeatable
 *   --in VR=VALUE     constant real input, set in initialization mode and
 *                     before every fmi2DoStep, repeatable
 *   --input-csv FILE  real inputs from a table: header "time,VR,VR,...",
 *                     rows of numbers, time ascending; linearly interpolated
 *                     at the communication point (held before the first and
 *                     after the last row), the same rule as fmpy's Input
 *   --out VR[,VR...]  real outputs to print (repeatable)
 *   --mode M          simulate (default) | state | serialize | reset | badstep
 *                     | badparam | nanstep | lifecycle | cycles | interleave
 *                     | badstate | drift   (fault and endurance checks, below)
 *                     | resume (CSV from grid index --split on: the state of
 *                     --load-state deserialized and set after initialization)
 *   --binary FILE     load this shared library instead of the FMU's binaries/
 *                     one (a platform FMI 2.0 has no folder name for)
 *   --load-state FILE resume: the serialized state to continue from (with
 *                     --dump-state: that state serialized again after it was set)
 *   --split N         step index at which state/serialize/nanstep/badstate act
 *                     (default N/2)
 *   --bad-step H      step size for badstep mode (repeatable; default 0, -step)
 *   --bad-set VR=V    badparam: one trial per option, a fresh instance with the
 *                     --set values plus VR=V (repeatable)
 *   --fault-in VR=V   nanstep: at step --split set input VR=V (e.g. nan, inf)
 *                     before one fmi2DoStep (repeatable, one try each)
 *   --set2 VR=VALUE   interleave: parameters of the second instance
 *   --in2 VR=VALUE    interleave: constant inputs of the second instance
 *                     (without --set2/--in2 it uses --set/--in)
 *   --cycles N        cycles: instantiate/free cycles measured (default 1000)
 *   --warmup N        cycles: cycles before the first RSS reading (default 50)
 *   --full-cycle      cycles: also initialize, step once and terminate
 *   --max-growth-kb K cycles: PASS limit on the VmRSS growth (default 10240)
 *   --every K         drift: read the outputs every K steps (default 1)
 *   --dump-state FILE serialize/badstate: write the serialized state at --split
 *   --try-state FILE  badstate: bytes to offer fmi2DeSerializeFMUstate besides
 *                     the built-in corruptions (repeatable)
 *   --plain-exit      end with exit() after fmi2FreeInstance instead of _exit
 *                     (measures the exit-time abort; see NOTES.md)
 *   --no-logging      instantiate with loggingOn = fmi2False
 *   --instance NAME   instance name (default "instance")
 *   --output FILE     write the CSV / CHECK lines to FILE instead of stdout
 *                     (an FMU's own prints go to stdout and would mix in)
 *
 * The communication grid is the one fmpy.simulate_fmu uses for output_interval
 * = step: t_n = start + n*step, each fmi2DoStep(t_n, t_{n+1} - t_n), stop when
 * t >= stop (math.isclose, rel_tol 1e-9); a last partial step is clipped to stop.
 *
 * Output (stdout, or --output FILE)
 *   simulate:  CSV "time,VR,..." then one row at start (after initialization)
 *              and one after every step, all numbers printed with %.17g.
 *   resume:    the same CSV from the row at grid index --split on.
 *   others:    lines "CHECK <name> PASS|FAIL <details>".
 *
 * Fault and endurance modes (each prints CHECK lines; FMI calls that are
 * expected to fail are not fatal to the host):
 *   badparam   per --bad-set: initialization must fail (not OK/Warning) with a
 *              message; then a healthy instance must still run (healthy_after).
 *   nanstep    run to --split; per --fault-in: the step must fail with a
 *              message and leave the outputs bit-identical; then the good
 *              inputs are set again, the run continues and must equal an
 *              undisturbed run of a second instance bit for bit (nan_retry).
 *   lifecycle  fmi2DoStep/fmi2GetReal before initialization, fmi2DoStep in
 *              initialization mode, fmi2GetReal/fmi2DoStep after fmi2Terminate:
 *              the statuses (and values) are reported; steps must fail.
 *   cycles     --warmup then --cycles instantiate/free cycles; VmRSS (from
 *              /proc/self/status; Windows: the working set) after the warm-up
 *              and at the end.
 *   interleave instance A (--set/--in) alone, instance B (--set2/--in2) alone,
 *              then both stepped alternately: each must equal its solo run.
 *   badstate   serialize at --split, then offer flipped bytes, truncations and
 *              every --try-state file to fmi2DeSerializeFMUstate (and, if that
 *              accepts them, fmi2SetFMUstate): each must be refused with a
 *              message; then the good bytes restore a bit-identical rerun.
 *   drift      constant inputs, --every K: max |output - initial output| over
 *              the run (PASS when every sampled output stays bit-identical).
 *
 * Exit status: 0 all well; 1 usage / loading error; 2 an FMI call returned
 * fmi2Discard, fmi2Error or fmi2Fatal (message on stderr); 3 a check failed.
 * FMU log messages go to stderr as "[fmu <status>] <instance> <category>: <msg>".
 * The program ends with fflush + _exit: a pythonfmu FMU finalizes its embedded
 * interpreter from a library destructor at process exit, which can abort.
 */
#define _GNU_SOURCE
#if defined(_WIN32) && !defined(__USE_MINGW_ANSI_STDIO)
#define __USE_MINGW_ANSI_STDIO 1   /* C99 printf/strtod: %zu, %.17g as on Linux */
#endif
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#if defined(_WIN32)
#define WIN32_LEAN_AND_MEAN
#include <windows.h>
#include <psapi.h>
#include <sys/types.h>
#define TC_BINARY_DIR "win64"
#define TC_BINARY_EXT ".dll"
#else
#include <dlfcn.h>
#include <unistd.h>
#define TC_BINARY_DIR "linux64"
#define TC_BINARY_EXT ".so"
#endif

/* ---- FMI 2.0 types (as in fmi2TypesPlatform.h / fmi2FunctionTypes.h) ---- */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
#define fmi2True 1
#define fmi2False 0

typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status,
                                   fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);

typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*fmi2InstantiateT)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                           const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef void (*fmi2FreeInstanceT)(fmi2Component);
typedef fmi2Status (*fmi2SetupExperimentT)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real,
                                           fmi2Boolean, fmi2Real);
typedef fmi2Status (*fmi2ComponentOnlyT)(fmi2Component);
typedef fmi2Status (*fmi2SetRealT)(fmi2Component, const fmi2ValueReference[], size_t,
                                   const fmi2Real[]);
typedef fmi2Status (*fmi2GetRealT)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
typedef fmi2Status (*fmi2DoStepT)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef fmi2Status (*fmi2GetFMUstateT)(fmi2Component, fmi2FMUstate *);
typedef fmi2Status (*fmi2SetFMUstateT)(fmi2Component, fmi2FMUstate);
typedef fmi2Status (*fmi2FreeFMUstateT)(fmi2Component, fmi2FMUstate *);
typedef fmi2Status (*fmi2SerializedFMUstateSizeT)(fmi2Component, fmi2FMUstate, size_t *);
typedef fmi2Status (*fmi2SerializeFMUstateT)(fmi2Component, fmi2FMUstate, fmi2Byte[], size_t);
typedef fmi2Status (*fmi2DeSerializeFMUstateT)(fmi2Component, const fmi2Byte[], size_t,
                                               fmi2FMUstate *);

typedef struct {
    fmi2InstantiateT Instantiate;
    fmi2FreeInstanceT FreeInstance;
    fmi2SetupExperimentT SetupExperiment;
    fmi2ComponentOnlyT EnterInitializationMode, ExitInitializationMode, Terminate, Reset;
    fmi2SetRealT SetReal;
    fmi2GetRealT GetReal;
    fmi2DoStepT DoStep;
    fmi2GetFMUstateT GetFMUstate;
    fmi2SetFMUstateT SetFMUstate;
    fmi2FreeFMUstateT FreeFMUstate;
    fmi2SerializedFMUstateSizeT SerializedFMUstateSize;
    fmi2SerializeFMUstateT SerializeFMUstate;
    fmi2DeSerializeFMUstateT DeSerializeFMUstate;
} Api;

/* ------------------------------------------------------------------ host -- */
typedef struct {
    int n_messages;     /* messages received since the last reset */
    int worst_status;   /* highest status seen in a message */
    char last_message[1024];
    char first_error[1024];   /* first message with status >= fmi2Discard */
} LogEnv;

static const char *status_name(int s)
{
    static const char *names[] = {"fmi2OK", "fmi2Warning", "fmi2Discard",
                                  "fmi2Error", "fmi2Fatal", "fmi2Pending"};
    return (s >= 0 && s <= 5) ? names[s] : "fmi2<unknown>";
}

/* The standard allows printf-style arguments in message; pythonfmu passes the
 * text as it is (no arguments), so it is printed verbatim: treating a Python
 * message that contains '%' as a format would read absent arguments. */
static void host_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    LogEnv *le = (LogEnv *)env;
    if (le) {
        le->n_messages++;
        if ((int)status > le->worst_status) le->worst_status = (int)status;
        snprintf(le->last_message, sizeof le->last_message, "%s", message ? message : "");
        if ((int)status >= fmi2Discard && le->first_error[0] == '\0')
            snprintf(le->first_error, sizeof le->first_error, "%s", message ? message : "");
    }
    fprintf(stderr, "[fmu %s] %s %s: %s\n", status_name((int)status), instance ? instance : "",
            category ? category : "", message ? message : "");
    fflush(stderr);
}

static int plain_exit;   /* --plain-exit: exit() (runs atexit handlers, library destructors) */

static void host_exit(int code)
{
    fflush(NULL);   /* every output stream, --output FILE included */
    if (plain_exit) exit(code);
    _exit(code);
}

static void die(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "fmi2_host: ");
    vfprintf(stderr, fmt, ap);
    fprintf(stderr, "\n");
    va_end(ap);
    host_exit(1);
}

/* Status of an FMI call: fmi2OK/fmi2Warning go on, anything else ends the
 * program with exit status 2 and the name of the call. */
static void check(fmi2Status s, const char *what, double t)
{
    if (s == fmi2OK || s == fmi2Warning) return;
    fprintf(stderr, "fmi2_host: %s returned %s at t=%.17g\n", what, status_name((int)s), t);
    host_exit(2);
}

/* the shared library: dlopen/dlsym, or LoadLibrary/GetProcAddress on Windows */
#if defined(_WIN32)
static void *open_library(const char *path)
{
    HMODULE m = LoadLibraryA(path);
    if (!m) die("LoadLibrary %s failed: error %lu", path, (unsigned long)GetLastError());
    return (void *)m;
}

static void *sym(void *lib, const char *name, int required)
{
    FARPROC f = GetProcAddress((HMODULE)lib, name);
    void *p;
    memcpy(&p, &f, sizeof p);   /* a function pointer as void *, as dlsym gives it */
    if (!p && required) die("symbol %s not found: error %lu", name, (unsigned long)GetLastError());
    return p;
}
#else
static void *open_library(const char *path)
{
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) die("dlopen %s failed: %s", path, dlerror());
    return lib;
}

static void *sym(void *lib, const char *name, int required)
{
    void *p = dlsym(lib, name);
    if (!p && required) die("symbol %s not found: %s", name, dlerror());
    return p;
}
#endif

/* ---------------------------------------------------------------- options -- */
#define MAXV 1024
static FILE *out;        /* results: stdout or --output FILE */

typedef struct {
    const char *dir, *model_id, *guid, *resources, *instance, *input_csv, *mode, *output;
    double start, stop, step;
    int have_stop, have_step, logging, split;
    size_t n_set, n_in, n_out, n_bad;
    fmi2ValueReference set_vr[MAXV], in_vr[MAXV], out_vr[MAXV];
    double set_val[MAXV], in_val[MAXV], bad_steps[MAXV];
    /* fault and endurance modes */
    size_t n_bad_set, n_fault, n_set2, n_in2, n_try;
    int have_second, full_cycle;
    long cycles, warmup, every, max_growth_kb;
    fmi2ValueReference bad_set_vr[MAXV], fault_vr[MAXV], set2_vr[MAXV], in2_vr[MAXV];
    double bad_set_val[MAXV], fault_val[MAXV], set2_val[MAXV], in2_val[MAXV];
    const char *dump_state, *try_state[MAXV], *binary, *load_state;
} Options;

typedef struct {         /* input table: nrows x (1 + ncols), row major */
    size_t nrows, ncols;
    fmi2ValueReference vr[MAXV];
    double *data;
} Table;

typedef struct {
    Options *o;
    Api *api;
    Table *table;
    LogEnv log;
    fmi2CallbackFunctions cb;
    fmi2Component c;
    double *inbuf;       /* constant + table inputs, in one SetReal */
    fmi2ValueReference *invr;
    size_t nin;
} Host;

static double parse_double(const char *s, const char *what)
{
    char *end;
    double v = strtod(s, &end);
    if (end == s || *end != '\0') die("bad number for %s: '%s'", what, s);
    return v;
}

static fmi2ValueReference parse_vr(const char *s, const char *what)
{
    char *end;
    unsigned long v = strtoul(s, &end, 10);
    if (end == s || *end != '\0') die("bad value reference for %s: '%s'", what, s);
    return (fmi2ValueReference)v;
}

static void parse_assignment(const char *arg, fmi2ValueReference *vr, double *val, const char *what)
{
    char buf[256];
    const char *eq = strchr(arg, '=');
    if (!eq || (size_t)(eq - arg) >= sizeof buf) die("%s expects VR=VALUE, got '%s'", what, arg);
    memcpy(buf, arg, (size_t)(eq - arg));
    buf[eq - arg] = '\0';
    *vr = parse_vr(buf, what);
    *val = parse_double(eq + 1, what);
}

static void parse_args(int argc, char **argv, Options *o)
{
    int i;
    memset(o, 0, sizeof *o);
    if (argc < 5) die("usage: %s FMU_DIR MODEL_IDENTIFIER GUID RESOURCE_URI --stop T --step H "
                      "[--start T] [--set VR=V]... [--in VR=V]... [--input-csv FILE] "
                      "[--out VR[,VR]]... [--mode simulate|state|serialize|reset|badstep|badparam|nanstep|lifecycle|cycles|interleave|badstate|drift] "
                      "[--split N] [--bad-step H]... [--no-logging] [--instance NAME] [--output FILE]", argv[0]);
    o->dir = argv[1];
    o->model_id = argv[2];
    o->guid = argv[3];
    o->resources = argv[4];
    o->instance = "instance";
    o->mode = "simulate";
    o->logging = 1;
    o->split = -1;
    o->cycles = 1000;
    o->warmup = 50;
    o->every = 1;
    o->max_growth_kb = 10240;
    for (i = 5; i < argc; i++) {
        const char *a = argv[i];
        const char *v = (i + 1 < argc) ? argv[i + 1] : NULL;
#define NEED_VALUE() do { if (!v) die("%s needs a value", a); i++; } while (0)
        if (!strcmp(a, "--stop")) { NEED_VALUE(); o->stop = parse_double(v, a); o->have_stop = 1; }
        else if (!strcmp(a, "--step")) { NEED_VALUE(); o->step = parse_double(v, a); o->have_step = 1; }
        else if (!strcmp(a, "--start")) { NEED_VALUE(); o->start = parse_double(v, a); }
        else if (!strcmp(a, "--set")) {
            NEED_VALUE();
            if (o->n_set >= MAXV) die("too many --set");
            parse_assignment(v, &o->set_vr[o->n_set], &o->set_val[o->n_set], a);
            o->n_set++;
        } else if (!strcmp(a, "--in")) {
            NEED_VALUE();
            if (o->n_in >= MAXV) die("too many --in");
            parse_assignment(v, &o->in_vr[o->n_in], &o->in_val[o->n_in], a);
            o->n_in++;
        } else if (!strcmp(a, "--out")) {
            char buf[4096], *tok, *save = NULL;
            NEED_VALUE();
            snprintf(buf, sizeof buf, "%s", v);
            for (tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
                if (o->n_out >= MAXV) die("too many outputs");
                o->out_vr[o->n_out++] = parse_vr(tok, a);
            }
        } else if (!strcmp(a, "--input-csv")) { NEED_VALUE(); o->input_csv = v; }
        else if (!strcmp(a, "--mode")) { NEED_VALUE(); o->mode = v; }
        else if (!strcmp(a, "--split")) { NEED_VALUE(); o->split = (int)parse_double(v, a); }
        else if (!strcmp(a, "--bad-step")) {
            NEED_VALUE();
            if (o->n_bad >= MAXV) die("too many --bad-step");
            o->bad_steps[o->n_bad++] = parse_double(v, a);
        } else if (!strcmp(a, "--bad-set")) {
            NEED_VALUE();
            if (o->n_bad_set >= MAXV) die("too many --bad-set");
            parse_assignment(v, &o->bad_set_vr[o->n_bad_set], &o->bad_set_val[o->n_bad_set], a);
            o->n_bad_set++;
        } else if (!strcmp(a, "--fault-in")) {
            NEED_VALUE();
            if (o->n_fault >= MAXV) die("too many --fault-in");
            parse_assignment(v, &o->fault_vr[o->n_fault], &o->fault_val[o->n_fault], a);
            o->n_fault++;
        } else if (!strcmp(a, "--set2")) {
            NEED_VALUE();
            if (o->n_set2 >= MAXV) die("too many --set2");
            parse_assignment(v, &o->set2_vr[o->n_set2], &o->set2_val[o->n_set2], a);
            o->n_set2++;
            o->have_second = 1;
        } else if (!strcmp(a, "--in2")) {
            NEED_VALUE();
            if (o->n_in2 >= MAXV) die("too many --in2");
            parse_assignment(v, &o->in2_vr[o->n_in2], &o->in2_val[o->n_in2], a);
            o->n_in2++;
            o->have_second = 1;
        } else if (!strcmp(a, "--cycles")) { NEED_VALUE(); o->cycles = (long)parse_double(v, a); }
        else if (!strcmp(a, "--warmup")) { NEED_VALUE(); o->warmup = (long)parse_double(v, a); }
        else if (!strcmp(a, "--full-cycle")) o->full_cycle = 1;
        else if (!strcmp(a, "--max-growth-kb")) { NEED_VALUE(); o->max_growth_kb = (long)parse_double(v, a); }
        else if (!strcmp(a, "--every")) {
            NEED_VALUE();
            o->every = (long)parse_double(v, a);
            if (o->every < 1) die("--every must be >= 1");
        } else if (!strcmp(a, "--dump-state")) { NEED_VALUE(); o->dump_state = v; }
        else if (!strcmp(a, "--try-state")) {
            NEED_VALUE();
            if (o->n_try >= MAXV) die("too many --try-state");
            o->try_state[o->n_try++] = v;
        } else if (!strcmp(a, "--binary")) { NEED_VALUE(); o->binary = v; }
        else if (!strcmp(a, "--load-state")) { NEED_VALUE(); o->load_state = v; }
        else if (!strcmp(a, "--plain-exit")) plain_exit = 1;
        else if (!strcmp(a, "--no-logging")) o->logging = 0;
        else if (!strcmp(a, "--instance")) { NEED_VALUE(); o->instance = v; }
        else if (!strcmp(a, "--output")) { NEED_VALUE(); o->output = v; }
        else die("unknown option '%s'", a);
#undef NEED_VALUE
    }
    if (!o->have_stop) die("--stop is required");
    if (!o->have_step) die("--step is required");
    if (strcmp(o->mode, "badstep") && !(o->step > 0)) die("--step must be > 0 (use --mode badstep)");
}

/* ------------------------------------------------------------ input table -- */
static void read_table(const char *path, Table *t)
{
    FILE *f = fopen(path, "r");
    char line[65536];
    size_t cap = 0, n = 0;
    memset(t, 0, sizeof *t);
    if (!f) die("cannot open input table %s", path);
    if (!fgets(line, sizeof line, f)) die("empty input table %s", path);
    {   /* header: time,VR,VR,... */
        char *save = NULL, *tok = strtok_r(line, ",\r\n", &save);
        if (!tok) die("bad header in %s", path);
        for (tok = strtok_r(NULL, ",\r\n", &save); tok; tok = strtok_r(NULL, ",\r\n", &save)) {
            if (t->ncols >= MAXV) die("too many columns in %s", path);
            t->vr[t->ncols++] = parse_vr(tok, "input table header");
        }
    }
    while (fgets(line, sizeof line, f)) {
        char *p = line, *end;
        size_t j;
        if (line[0] == '\n' || line[0] == '\r' || line[0] == '\0') continue;
        if (n + 1 > cap) {
            cap = cap ? 2 * cap : 256;
            t->data = (double *)realloc(t->data, cap * (t->ncols + 1) * sizeof(double));
            if (!t->data) die("out of memory");
        }
        for (j = 0; j <= t->ncols; j++) {
            double v = strtod(p, &end);
            if (end == p) die("bad number in %s row %zu column %zu", path, n + 1, j);
            t->data[n * (t->ncols + 1) + j] = v;
            p = end;
            while (*p == ',' || *p == ' ') p++;
        }
        n++;
    }
    fclose(f);
    if (n == 0) die("no rows in %s", path);
    t->nrows = n;
}

static int isclose(double a, double b)
{
    return a == b || fabs(a - b) <= 1e-9 * (fabs(a) > fabs(b) ? fabs(a) : fabs(b));
}

/* fmpy.simulation.Input.interpolate for continuous signals, after_event=True */
static void table_values(const Table *t, double time, double *out)
{
    size_t w = t->ncols + 1, i0 = 0, j;
    const double *d = t->data;
    while (i0 < t->nrows && d[i0 * w] < time) i0++;   /* numpy searchsorted, side left */
    if (i0 == 0 || i0 == t->nrows) {
        size_t r = (i0 == 0) ? 0 : t->nrows - 1;
        for (j = 0; j < t->ncols; j++) out[j] = d[r * w + 1 + j];
        return;
    }
    if (isclose(time, d[i0 * w]) && i0 < t->nrows - 1 && isclose(d[i0 * w], d[(i0 + 1) * w])) {
        while (i0 < t->nrows - 1 && isclose(d[i0 * w], d[(i0 + 1) * w])) i0++;
        for (j = 0; j < t->ncols; j++) out[j] = d[i0 * w + 1 + j];
        return;
    }
    {
        double t0 = d[(i0 - 1) * w], t1 = d[i0 * w];
        double w0 = (t1 - time) / (t1 - t0), w1 = 1 - w0;
        for (j = 0; j < t->ncols; j++)
            out[j] = w0 * d[(i0 - 1) * w + 1 + j] + w1 * d[i0 * w + 1 + j];
    }
}

/* ------------------------------------------------------------ simulation -- */
static void load_api(const Options *o, Api *api)
{
    char path[4096];
    void *lib;
    if (o->binary) snprintf(path, sizeof path, "%s", o->binary);
    else snprintf(path, sizeof path, "%s/binaries/" TC_BINARY_DIR "/%s" TC_BINARY_EXT, o->dir, o->model_id);
    lib = open_library(path);
    api->Instantiate = (fmi2InstantiateT)sym(lib, "fmi2Instantiate", 1);
    api->FreeInstance = (fmi2FreeInstanceT)sym(lib, "fmi2FreeInstance", 1);
    api->SetupExperiment = (fmi2SetupExperimentT)sym(lib, "fmi2SetupExperiment", 1);
    api->EnterInitializationMode = (fmi2ComponentOnlyT)sym(lib, "fmi2EnterInitializationMode", 1);
    api->ExitInitializationMode = (fmi2ComponentOnlyT)sym(lib, "fmi2ExitInitializationMode", 1);
    api->Terminate = (fmi2ComponentOnlyT)sym(lib, "fmi2Terminate", 1);
    api->Reset = (fmi2ComponentOnlyT)sym(lib, "fmi2Reset", 1);
    api->SetReal = (fmi2SetRealT)sym(lib, "fmi2SetReal", 1);
    api->GetReal = (fmi2GetRealT)sym(lib, "fmi2GetReal", 1);
    api->DoStep = (fmi2DoStepT)sym(lib, "fmi2DoStep", 1);
    api->GetFMUstate = (fmi2GetFMUstateT)sym(lib, "fmi2GetFMUstate", 0);
    api->SetFMUstate = (fmi2SetFMUstateT)sym(lib, "fmi2SetFMUstate", 0);
    api->FreeFMUstate = (fmi2FreeFMUstateT)sym(lib, "fmi2FreeFMUstate", 0);
    api->SerializedFMUstateSize = (fmi2SerializedFMUstateSizeT)sym(lib, "fmi2SerializedFMUstateSize", 0);
    api->SerializeFMUstate = (fmi2SerializeFMUstateT)sym(lib, "fmi2SerializeFMUstate", 0);
    api->DeSerializeFMUstate = (fmi2DeSerializeFMUstateT)sym(lib, "fmi2DeSerializeFMUstate", 0);
    /* the library is never dlclose'd: unloading an embedded interpreter is unsafe */
}

static void instantiate(Host *h)
{
    h->log.n_messages = 0;
    h->log.worst_status = 0;
    h->c = h->api->Instantiate(h->o->instance, fmi2CoSimulation, h->o->guid, h->o->resources,
                               &h->cb, fmi2False, h->o->logging ? fmi2True : fmi2False);
    if (!h->c) {
        fprintf(stderr, "fmi2_host: fmi2Instantiate returned NULL%s\n",
                h->o->logging ? "" : " (logging is off: the FMU's reason was not reported)");
        host_exit(2);
    }
}

static void apply_inputs(Host *h, double t, const char *when)
{
    size_t j, n = 0;
    if (h->nin == 0) return;
    for (j = 0; j < h->o->n_in; j++) h->inbuf[n++] = h->o->in_val[j];
    if (h->table) { table_values(h->table, t, h->inbuf + n); n += h->table->ncols; }
    check(h->api->SetReal(h->c, h->invr, n, h->inbuf), when, t);
}

/* setup experiment, parameters, initialization mode with inputs */
static void initialize(Host *h)
{
    const Options *o = h->o;
    check(h->api->SetupExperiment(h->c, fmi2False, 0.0, o->start, fmi2True, o->stop),
          "fmi2SetupExperiment", o->start);
    if (o->n_set) check(h->api->SetReal(h->c, o->set_vr, o->n_set, o->set_val), "fmi2SetReal(--set)", o->start);
    check(h->api->EnterInitializationMode(h->c), "fmi2EnterInitializationMode", o->start);
    apply_inputs(h, o->start, "fmi2SetReal(inputs, initialization)");
    check(h->api->ExitInitializationMode(h->c), "fmi2ExitInitializationMode", o->start);
}

/* The grid: number of points after start, following fmpy's loop. */
static int grid_size(const Options *o)
{
    int n = 0;
    double t = o->start;
    while (!(t > o->stop || isclose(t, o->stop))) {
        double next = o->start + (n + 1) * o->step;
        if (next > o->stop && !isclose(next, o->stop)) next = o->stop;
        t = next;
        n++;
        if (n > 100000000) die("too many steps");
    }
    return n;
}

static double grid_time(const Options *o, int n, int npoints)
{
    double t;
    if (n == 0) return o->start;
    t = o->start + n * o->step;
    if (n == npoints && t > o->stop && !isclose(t, o->stop)) t = o->stop;
    return t;
}

static void get_outputs(Host *h, double t, double *row)
{
    if (h->o->n_out) check(h->api->GetReal(h->c, h->o->out_vr, h->o->n_out, row), "fmi2GetReal", t);
}

/* steps from grid index n0 to n1, rows[(n - n0 - 1) * nout] after each step */
static void run_steps(Host *h, int n0, int n1, int npoints, double *rows)
{
    int n;
    for (n = n0; n < n1; n++) {
        double t = grid_time(h->o, n, npoints), tn = grid_time(h->o, n + 1, npoints);
        apply_inputs(h, t, "fmi2SetReal(inputs)");
        check(h->api->DoStep(h->c, t, tn - t, fmi2True), "fmi2DoStep", t);
        if (rows) get_outputs(h, tn, rows + (size_t)(n - n0) * h->o->n_out);
    }
}

static int report(const char *name, int pass, const char *fmt, ...)
{
    va_list ap;
    fprintf(out, "CHECK %s %s ", name, pass ? "PASS" : "FAIL");
    va_start(ap, fmt);
    vfprintf(out, fmt, ap);
    va_end(ap);
    fprintf(out, "\n");
    fflush(out);
    return pass;
}

static size_t first_difference(const double *a, const double *b, size_t n)
{
    size_t i;
    for (i = 0; i < n; i++)
        if (memcmp(&a[i], &b[i], sizeof(double)) != 0) return i;
    return n;
}

static void require_state_api(const Api *api, int serialize)
{
    if (!api->GetFMUstate || !api->SetFMUstate || !api->FreeFMUstate)
        die("the FMU does not export fmi2GetFMUstate/fmi2SetFMUstate/fmi2FreeFMUstate");
    if (serialize && (!api->SerializedFMUstateSize || !api->SerializeFMUstate || !api->DeSerializeFMUstate))
        die("the FMU does not export the fmi2*SerializeFMUstate functions");
}

static double *alloc_rows(size_t nrows, size_t nout)
{
    double *p = (double *)calloc(nrows * nout + 1, sizeof(double));
    if (!p) die("out of memory");
    return p;
}

/* ------------------------------------------------- fault / endurance modes -- */
static int bad_status(fmi2Status s) { return s != fmi2OK && s != fmi2Warning && s != fmi2Pending; }

static void reset_log(LogEnv *le)
{
    le->n_messages = 0;
    le->worst_status = 0;
    le->last_message[0] = '\0';
    le->first_error[0] = '\0';
}

static void host_setup(Host *h, Options *o, Api *api, Table *table)
{
    size_t j, n = 0;
    memset(h, 0, sizeof *h);
    h->o = o;
    h->api = api;
    h->table = table;
    h->cb.logger = host_logger;
    h->cb.allocateMemory = calloc;
    h->cb.freeMemory = free;
    h->cb.stepFinished = NULL;
    h->cb.componentEnvironment = &h->log;
    h->nin = o->n_in + (table ? table->ncols : 0);
    h->invr = (fmi2ValueReference *)calloc(h->nin + 1, sizeof(fmi2ValueReference));
    h->inbuf = (double *)calloc(h->nin + 1, sizeof(double));
    if (!h->invr || !h->inbuf) die("out of memory");
    for (j = 0; j < o->n_in; j++) h->invr[n++] = o->in_vr[j];
    if (table) for (j = 0; j < table->ncols; j++) h->invr[n++] = table->vr[j];
}

/* initialize() that does not end the host: returns the first failing status
 * (fmi2OK if none) and names the call in *failed; extra_vr/extra_val (may be
 * NULL) is set after the --set values, its status in *extra_status. */
static fmi2Status try_initialize(Host *h, const fmi2ValueReference *extra_vr, const double *extra_val,
                                 fmi2Status *extra_status, const char **failed)
{
    const Options *o = h->o;
    fmi2Status s;
    *failed = "";
#define TRY(call, name) do { s = (call); if (bad_status(s)) { *failed = (name); return s; } } while (0)
    TRY(h->api->SetupExperiment(h->c, fmi2False, 0.0, o->start, fmi2True, o->stop), "fmi2SetupExperiment");
    if (o->n_set) TRY(h->api->SetReal(h->c, o->set_vr, o->n_set, o->set_val), "fmi2SetReal(--set)");
    if (extra_vr) {
        s = h->api->SetReal(h->c, extra_vr, 1, extra_val);
        if (extra_status) *extra_status = s;
        if (bad_status(s)) { *failed = "fmi2SetReal(--bad-set)"; return s; }
    }
    TRY(h->api->EnterInitializationMode(h->c), "fmi2EnterInitializationMode");
    if (h->nin) {
        size_t j, n = 0;
        for (j = 0; j < o->n_in; j++) h->inbuf[n++] = o->in_val[j];
        if (h->table) { table_values(h->table, o->start, h->inbuf + n); n += h->table->ncols; }
        TRY(h->api->SetReal(h->c, h->invr, n, h->inbuf), "fmi2SetReal(inputs, initialization)");
    }
    TRY(h->api->ExitInitializationMode(h->c), "fmi2ExitInitializationMode");
#undef TRY
    return fmi2OK;
}

static void free_instance(Host *h)
{
    if (h->c) h->api->FreeInstance(h->c);
    h->c = NULL;
}

static int all_finite(const double *x, size_t n)
{
    size_t i;
    for (i = 0; i < n; i++) if (!isfinite(x[i])) return 0;
    return 1;
}

static int mode_badparam(Host *h)
{
    Options *o = h->o;
    int npoints = grid_size(o), ok = 1;
    size_t k, nout = o->n_out;
    double *row = alloc_rows(1, nout);
    if (o->n_bad_set == 0) die("badparam needs at least one --bad-set VR=VALUE");
    for (k = 0; k < o->n_bad_set; k++) {
        fmi2Status s_set = fmi2OK, s_init, s_step;
        const char *failed;
        char name[128];
        instantiate(h);
        reset_log(&h->log);
        s_init = try_initialize(h, &o->bad_set_vr[k], &o->bad_set_val[k], &s_set, &failed);
        s_step = h->api->DoStep(h->c, o->start, o->step, fmi2True);
        snprintf(name, sizeof name, "badparam[%u=%.17g]", o->bad_set_vr[k], o->bad_set_val[k]);
        ok &= report(name, bad_status(s_init) && bad_status(s_step) && h->log.n_messages > 0,
                     "failed=%s status=%s set_status=%s step_status=%s messages=%d worst_logged=%s "
                     "first_error=\"%s\"", failed, status_name((int)s_init), status_name((int)s_set),
                     status_name((int)s_step), h->log.n_messages, status_name(h->log.worst_status),
                     h->log.first_error);
        free_instance(h);
    }
    /* the process is still healthy: a good instance runs the whole grid */
    instantiate(h);
    initialize(h);
    run_steps(h, 0, npoints, npoints, NULL);
    get_outputs(h, o->stop, row);
    ok &= report("healthy_after", all_finite(row, nout), "steps=%d outputs_finite=%d", npoints,
                 all_finite(row, nout));
    check(h->api->Terminate(h->c), "fmi2Terminate", o->stop);
    free_instance(h);
    return ok;
}

static int mode_nanstep(Host *h)
{
    Options *o = h->o;
    int npoints = grid_size(o), ok = 1, k;
    size_t f, j, nout = o->n_out, nrest, d;
    double *a, *b, *at_k = alloc_rows(1, nout), *after = alloc_rows(1, nout), tk, tk1;
    if (o->n_fault == 0) die("nanstep needs at least one --fault-in VR=VALUE");
    for (f = 0; f < o->n_fault; f++) {
        int found = 0;
        for (j = 0; j < h->nin; j++) found |= h->invr[j] == o->fault_vr[f];
        if (!found) die("--fault-in %u: the input must also be given (--in or --input-csv), "
                        "so that the retry sets a good value again", o->fault_vr[f]);
    }
    k = (o->split >= 0 && o->split < npoints) ? o->split : npoints / 2;
    nrest = (size_t)(npoints - k);
    a = alloc_rows(nrest, nout);
    b = alloc_rows(nrest, nout);
    tk = grid_time(o, k, npoints);
    tk1 = grid_time(o, k + 1, npoints);

    instantiate(h);
    initialize(h);
    run_steps(h, 0, k, npoints, NULL);
    get_outputs(h, tk, at_k);
    for (f = 0; f < o->n_fault; f++) {
        fmi2Status s_set, s;
        char name[128];
        apply_inputs(h, tk, "fmi2SetReal(inputs)");
        reset_log(&h->log);
        s_set = h->api->SetReal(h->c, &o->fault_vr[f], 1, &o->fault_val[f]);
        s = h->api->DoStep(h->c, tk, tk1 - tk, fmi2True);
        apply_inputs(h, tk, "fmi2SetReal(inputs)");   /* outputs with feedthrough see the input */
        get_outputs(h, tk, after);
        d = first_difference(at_k, after, nout);
        snprintf(name, sizeof name, "nanstep[%u=%.17g]", o->fault_vr[f], o->fault_val[f]);
        ok &= report(name, bad_status(s) && h->log.n_messages > 0 && d == nout,
                     "t=%.17g status=%s set_status=%s messages=%d worst_logged=%s outputs_unchanged=%d "
                     "first_error=\"%s\"", tk, status_name((int)s), status_name((int)s_set),
                     h->log.n_messages, status_name(h->log.worst_status), d == nout, h->log.first_error);
    }
    run_steps(h, k, npoints, npoints, a);      /* good inputs are set again before every step */
    check(h->api->Terminate(h->c), "fmi2Terminate", o->stop);
    free_instance(h);

    instantiate(h);                             /* undisturbed reference run */
    initialize(h);
    run_steps(h, 0, k, npoints, NULL);
    run_steps(h, k, npoints, npoints, b);
    check(h->api->Terminate(h->c), "fmi2Terminate", o->stop);
    free_instance(h);
    d = first_difference(a, b, nrest * nout);
    ok &= report("nan_retry", d == nrest * nout, "split=%d steps_after=%zu values=%zu first_difference=%zd",
                 k, nrest, nrest * nout, d == nrest * nout ? (ssize_t)-1 : (ssize_t)d);
    return ok;
}

static int mode_lifecycle(Host *h)
{
    Options *o = h->o;
    int npoints = grid_size(o), ok = 1;
    size_t nout = o->n_out, d;
    double *row = alloc_rows(1, nout), *last = alloc_rows(1, nout), *after = alloc_rows(1, nout);
    fmi2Status s;
    const char *failed;
    if (nout == 0) die("lifecycle needs --out");

    /* 1. no fmi2SetupExperiment / initialization at all */
    instantiate(h);
    reset_log(&h->log);
    s = h->api->DoStep(h->c, o->start, o->step, fmi2True);
    ok &= report("dostep_before_init", bad_status(s) && h->log.n_messages > 0,
                 "status=%s messages=%d worst_logged=%s first_error=\"%s\"", status_name((int)s),
                 h->log.n_messages, status_name(h->log.worst_status), h->log.first_error);
    reset_log(&h->log);
    s = h->api->GetReal(h->c, o->out_vr, nout, row);
    report("getreal_before_init", 1, "status=%s first_value=%.17g all_finite=%d messages=%d",
           status_name((int)s), row[0], all_finite(row, nout), h->log.n_messages);
    free_instance(h);

    /* 2. fmi2DoStep in initialization mode */
    instantiate(h);
    check(h->api->SetupExperiment(h->c, fmi2False, 0.0, o->start, fmi2True, o->stop),
          "fmi2SetupExperiment", o->start);
    if (o->n_set) check(h->api->SetReal(h->c, o->set_vr, o->n_set, o->set_val), "fmi2SetReal(--set)", o->start);
    check(h->api->EnterInitializationMode(h->c), "fmi2EnterInitializationMode", o->start);
    reset_log(&h->log);
    s = h->api->DoStep(h->c, o->start, o->step, fmi2True);
    ok &= report("dostep_in_initialization_mode", bad_status(s) && h->log.n_messages > 0,
                 "status=%s messages=%d first_error=\"%s\"", status_name((int)s), h->log.n_messages,
                 h->log.first_error);
    apply_inputs(h, o->start, "fmi2SetReal(inputs, initialization)");
    s = h->api->ExitInitializationMode(h->c);
    ok &= report("init_after_refused_step", !bad_status(s), "status=%s", status_name((int)s));
    if (bad_status(s)) return 0;

    /* 3. a normal run, then calls after fmi2Terminate */
    run_steps(h, 0, npoints, npoints, NULL);
    get_outputs(h, o->stop, last);
    s = h->api->Terminate(h->c);
    ok &= report("terminate", !bad_status(s), "status=%s", status_name((int)s));
    reset_log(&h->log);
    s = h->api->GetReal(h->c, o->out_vr, nout, after);
    d = first_difference(last, after, nout);
    ok &= report("getreal_after_terminate", bad_status(s) || d == nout,
                 "status=%s values_equal_last=%d messages=%d", status_name((int)s),
                 !bad_status(s) && d == nout, h->log.n_messages);
    reset_log(&h->log);
    /* FMI 2.0 forbids fmi2SetReal in Terminated: the FMU may refuse it (an error status, not fatal) */
    s = h->nin ? h->api->SetReal(h->c, h->invr, h->nin, h->inbuf) : fmi2OK;
    ok &= report("setreal_after_terminate", s == fmi2OK || bad_status(s), "status=%s", status_name((int)s));
    reset_log(&h->log);
    s = h->api->DoStep(h->c, o->stop, o->step, fmi2True);
    ok &= report("dostep_after_terminate", bad_status(s) && h->log.n_messages > 0,
                 "status=%s messages=%d first_error=\"%s\"", status_name((int)s), h->log.n_messages,
                 h->log.first_error);
    s = h->api->GetReal(h->c, o->out_vr, nout, after);
    d = first_difference(last, after, nout);
    ok &= report("getreal_after_refused_step", bad_status(s) || d == nout, "status=%s values_equal_last=%d",
                 status_name((int)s), !bad_status(s) && d == nout);
    free_instance(h);
    (void)failed;
    return ok;
}

#if defined(_WIN32)
static long rss_kb(void)
{
    PROCESS_MEMORY_COUNTERS pmc;
    if (!GetProcessMemoryInfo(GetCurrentProcess(), &pmc, sizeof pmc)) return -1;
    return (long)(pmc.WorkingSetSize / 1024);
}
#else
static long rss_kb(void)
{
    char line[256];
    long kb = -1;
    FILE *f = fopen("/proc/self/status", "r");
    if (!f) return -1;
    while (fgets(line, sizeof line, f))
        if (!strncmp(line, "VmRSS:", 6)) { kb = strtol(line + 6, NULL, 10); break; }
    fclose(f);
    return kb;
}
#endif

static void one_cycle(Host *h)
{
    instantiate(h);
    if (h->o->full_cycle) {
        initialize(h);
        apply_inputs(h, h->o->start, "fmi2SetReal(inputs)");
        check(h->api->DoStep(h->c, h->o->start, h->o->step, fmi2True), "fmi2DoStep", h->o->start);
        check(h->api->Terminate(h->c), "fmi2Terminate", h->o->start);
    }
    free_instance(h);
}

static int mode_cycles(Host *h)
{
    const Options *o = h->o;
    long i, r0, r1, r2;
    r0 = rss_kb();
    for (i = 0; i < o->warmup; i++) one_cycle(h);
    r1 = rss_kb();
    for (i = 0; i < o->cycles; i++) one_cycle(h);
    r2 = rss_kb();
    return report("cycles", r1 > 0 && r2 > 0 && r2 - r1 <= o->max_growth_kb,
                  "warmup=%ld cycles=%ld full=%d rss_start_kb=%ld rss_warm_kb=%ld rss_end_kb=%ld "
                  "growth_kb=%ld per_cycle_bytes=%.1f limit_kb=%ld", o->warmup, o->cycles, o->full_cycle,
                  r0, r1, r2, r2 - r1, o->cycles ? (r2 - r1) * 1024.0 / o->cycles : 0.0, o->max_growth_kb);
}

static void solo_run(Host *h, int npoints, double *rows)
{
    instantiate(h);
    initialize(h);
    get_outputs(h, h->o->start, rows);
    run_steps(h, 0, npoints, npoints, rows + h->o->n_out);
    check(h->api->Terminate(h->c), "fmi2Terminate", h->o->stop);
    free_instance(h);
}

static int mode_interleave(Host *ha, Host *hb)
{
    int npoints = grid_size(ha->o), n, ok = 1;
    size_t nout = ha->o->n_out, nrows = (size_t)npoints + 1, d;
    double *a_solo = alloc_rows(nrows, nout), *b_solo = alloc_rows(nrows, nout);
    double *a_int = alloc_rows(nrows, nout), *b_int = alloc_rows(nrows, nout);
    solo_run(ha, npoints, a_solo);
    solo_run(hb, npoints, b_solo);
    instantiate(ha);
    instantiate(hb);
    initialize(ha);
    initialize(hb);
    get_outputs(ha, ha->o->start, a_int);
    get_outputs(hb, hb->o->start, b_int);
    for (n = 0; n < npoints; n++) {
        run_steps(ha, n, n + 1, npoints, a_int + (size_t)(n + 1) * nout);
        run_steps(hb, n, n + 1, npoints, b_int + (size_t)(n + 1) * nout);
    }
    check(ha->api->Terminate(ha->c), "fmi2Terminate(A)", ha->o->stop);
    check(hb->api->Terminate(hb->c), "fmi2Terminate(B)", hb->o->stop);
    free_instance(ha);
    free_instance(hb);
    d = first_difference(a_solo, a_int, nrows * nout);
    ok &= report("interleave_A", d == nrows * nout, "points=%zu values=%zu first_difference=%zd", nrows,
                 nrows * nout, d == nrows * nout ? (ssize_t)-1 : (ssize_t)d);
    d = first_difference(b_solo, b_int, nrows * nout);
    ok &= report("interleave_B", d == nrows * nout, "points=%zu values=%zu first_difference=%zd", nrows,
                 nrows * nout, d == nrows * nout ? (ssize_t)-1 : (ssize_t)d);
    d = first_difference(a_solo, b_solo, nrows * nout);
    ok &= report("instances_differ", d < nrows * nout, "first_difference=%zd",
                 d == nrows * nout ? (ssize_t)-1 : (ssize_t)d);
    return ok;
}

static fmi2Byte *read_file_bytes(const char *path, size_t *size)
{
    FILE *f = fopen(path, "rb");
    fmi2Byte *buf;
    long n;
    if (!f) die("cannot open %s", path);
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    fseek(f, 0, SEEK_SET);
    buf = (fmi2Byte *)calloc((size_t)n + 1, 1);
    if (!buf) die("out of memory");
    if (n > 0 && fread(buf, 1, (size_t)n, f) != (size_t)n) die("cannot read %s", path);
    fclose(f);
    *size = (size_t)n;
    return buf;
}

static void write_file_bytes(const char *path, const fmi2Byte *buf, size_t size)
{
    FILE *f = fopen(path, "wb");
    if (!f || fwrite(buf, 1, size, f) != size) die("cannot write %s", path);
    fclose(f);
}

/* the serialized state at grid index k of a fresh run (instance left at k) */
static fmi2Byte *state_at(Host *h, int k, int npoints, size_t *size)
{
    fmi2FMUstate st = NULL;
    fmi2Byte *bytes;
    double tk = grid_time(h->o, k, npoints);
    instantiate(h);
    initialize(h);
    run_steps(h, 0, k, npoints, NULL);
    check(h->api->GetFMUstate(h->c, &st), "fmi2GetFMUstate", tk);
    check(h->api->SerializedFMUstateSize(h->c, st, size), "fmi2SerializedFMUstateSize", tk);
    bytes = (fmi2Byte *)calloc(*size + 1, 1);
    if (!bytes) die("out of memory");
    check(h->api->SerializeFMUstate(h->c, st, bytes, *size), "fmi2SerializeFMUstate", tk);
    check(h->api->FreeFMUstate(h->c, &st), "fmi2FreeFMUstate", tk);
    return bytes;
}

static int mode_badstate(Host *h)
{
    Options *o = h->o;
    int npoints = grid_size(o), k, ok = 1;
    size_t size, nout = o->n_out, nrest, d, i, ncase = 0;
    fmi2Byte *good, *buf;
    double *a, *b, *at_k = alloc_rows(1, nout), *restored = alloc_rows(1, nout), tk;
    struct { char name[96]; fmi2Byte *data; size_t size; } cases[64 + MAXV];
    fmi2FMUstate st = NULL;

    require_state_api(h->api, 1);
    k = (o->split >= 0 && o->split <= npoints) ? o->split : npoints / 2;
    tk = grid_time(o, k, npoints);
    nrest = (size_t)(npoints - k);
    a = alloc_rows(nrest, nout);
    b = alloc_rows(nrest, nout);
    good = state_at(h, k, npoints, &size);
    get_outputs(h, tk, at_k);
    if (o->dump_state) write_file_bytes(o->dump_state, good, size);
    run_steps(h, k, npoints, npoints, a);                /* the original continuation */
    free_instance(h);

    {   /* built-in corruptions: single flipped bits, truncations, an extra byte, zeros */
        size_t flips[] = {0, 7, 8, 39, 40, size / 2, size - 1};
        size_t cuts[] = {size - 1, size / 2, 40, 8, 0};
        for (i = 0; i < sizeof flips / sizeof flips[0]; i++) {
            if (flips[i] >= size) continue;
            buf = (fmi2Byte *)calloc(size + 1, 1);
            memcpy(buf, good, size);
            buf[flips[i]] ^= 0x01;
            snprintf(cases[ncase].name, sizeof cases[ncase].name, "flip@%zu", flips[i]);
            cases[ncase].data = buf;
            cases[ncase++].size = size;
        }
        for (i = 0; i < sizeof cuts / sizeof cuts[0]; i++) {
            if (cuts[i] >= size) continue;
            snprintf(cases[ncase].name, sizeof cases[ncase].name, "truncate@%zu", cuts[i]);
            cases[ncase].data = good;
            cases[ncase++].size = cuts[i];
        }
        buf = (fmi2Byte *)calloc(size + 2, 1);
        memcpy(buf, good, size);
        buf[size] = '}';
        snprintf(cases[ncase].name, sizeof cases[ncase].name, "extra_byte");
        cases[ncase].data = buf;
        cases[ncase++].size = size + 1;
        snprintf(cases[ncase].name, sizeof cases[ncase].name, "zeros");
        cases[ncase].data = (fmi2Byte *)calloc(size + 1, 1);
        cases[ncase++].size = size;
        for (i = 0; i < o->n_try; i++) {
            const char *base = strrchr(o->try_state[i], '/');
            snprintf(cases[ncase].name, sizeof cases[ncase].name, "file:%s", base ? base + 1 : o->try_state[i]);
            cases[ncase].data = read_file_bytes(o->try_state[i], &cases[ncase].size);
            ncase++;
        }
    }
    for (i = 0; i < ncase; i++) {   /* each offered to a fresh, initialized instance */
        fmi2Status s_de, s_set = fmi2OK;
        char name[128];
        instantiate(h);
        initialize(h);
        reset_log(&h->log);
        st = NULL;
        s_de = h->api->DeSerializeFMUstate(h->c, cases[i].data, cases[i].size, &st);
        if (!bad_status(s_de)) {
            s_set = h->api->SetFMUstate(h->c, st);
            h->api->FreeFMUstate(h->c, &st);
        }
        snprintf(name, sizeof name, "badstate[%.90s]", cases[i].name);
        ok &= report(name, (bad_status(s_de) || bad_status(s_set)) && h->log.n_messages > 0,
                     "bytes=%zu deserialize=%s set=%s messages=%d worst_logged=%s first_error=\"%s\"",
                     cases[i].size, status_name((int)s_de),
                     bad_status(s_de) ? "not_called" : status_name((int)s_set), h->log.n_messages,
                     status_name(h->log.worst_status), h->log.first_error);
        free_instance(h);
    }
    /* the good bytes still restore a bit-identical continuation in a fresh instance */
    instantiate(h);
    initialize(h);
    check(h->api->DeSerializeFMUstate(h->c, good, size, &st), "fmi2DeSerializeFMUstate", tk);
    check(h->api->SetFMUstate(h->c, st), "fmi2SetFMUstate", tk);
    check(h->api->FreeFMUstate(h->c, &st), "fmi2FreeFMUstate", tk);
    get_outputs(h, tk, restored);
    run_steps(h, k, npoints, npoints, b);
    check(h->api->Terminate(h->c), "fmi2Terminate", o->stop);
    free_instance(h);
    d = first_difference(a, b, nrest * nout);
    ok &= report("badstate_recovery", d == nrest * nout && first_difference(at_k, restored, nout) == nout,
                 "bytes=%zu split=%d steps_after=%zu first_difference=%zd", size, k, nrest,
                 d == nrest * nout ? (ssize_t)-1 : (ssize_t)d);
    return ok;
}

static int mode_drift(Host *h)
{
    const Options *o = h->o;
    int npoints = grid_size(o), n, ok;
    size_t j, nout = o->n_out, worst = 0;
    long samples = 0, differing = 0, first = -1;
    double *ref = alloc_rows(1, nout), *row = alloc_rows(1, nout), *dev = alloc_rows(1, nout);
    if (nout == 0) die("drift needs --out");
    instantiate(h);
    initialize(h);
    get_outputs(h, o->start, ref);
    for (n = 0; n < npoints; n++) {
        run_steps(h, n, n + 1, npoints, NULL);
        if ((n + 1) % o->every == 0 || n + 1 == npoints) {
            int differs = 0;
            get_outputs(h, grid_time(o, n + 1, npoints), row);
            samples++;
            for (j = 0; j < nout; j++) {
                if (memcmp(&row[j], &ref[j], sizeof(double)) != 0) {
                    double e = fabs(row[j] - ref[j]);
                    differs = 1;
                    if (!(e <= dev[j])) dev[j] = isnan(e) ? INFINITY : e;
                }
            }
            if (differs) { differing++; if (first < 0) first = n + 1; }
        }
    }
    check(h->api->Terminate(h->c), "fmi2Terminate", o->stop);
    free_instance(h);
    for (j = 0; j < nout; j++) {
        if (dev[j] > dev[worst]) worst = j;
        fprintf(out, "VALUE drift_max_abs[%u] %.17g\n", o->out_vr[j], dev[j]);
    }
    ok = report("drift", differing == 0, "steps=%d every=%ld samples=%ld differing_samples=%ld "
                "first_differing_step=%ld max_abs_deviation=%.17g worst_vr=%u", npoints, o->every, samples,
                differing, first, dev[worst], o->out_vr[worst]);
    return ok;
}

int main(int argc, char **argv)
{
    Options o;
    Api api;
    Table table;
    Host h;
    int npoints, ok = 1;
    size_t nout;

    parse_args(argc, argv, &o);
    out = stdout;
    if (o.output && !(out = fopen(o.output, "w"))) die("cannot write %s", o.output);
    nout = o.n_out;
    memset(&api, 0, sizeof api);
    if (o.input_csv) read_table(o.input_csv, &table);
    host_setup(&h, &o, &api, o.input_csv ? &table : NULL);

    load_api(&o, &api);

    if (!strcmp(o.mode, "badparam")) host_exit(mode_badparam(&h) ? 0 : 3);
    if (!strcmp(o.mode, "nanstep")) host_exit(mode_nanstep(&h) ? 0 : 3);
    if (!strcmp(o.mode, "lifecycle")) host_exit(mode_lifecycle(&h) ? 0 : 3);
    if (!strcmp(o.mode, "cycles")) host_exit(mode_cycles(&h) ? 0 : 3);
    if (!strcmp(o.mode, "badstate")) host_exit(mode_badstate(&h) ? 0 : 3);
    if (!strcmp(o.mode, "drift")) host_exit(mode_drift(&h) ? 0 : 3);
    if (!strcmp(o.mode, "interleave")) {
        static Options o2;
        static Host h2;
        o2 = o;
        o2.instance = "instanceB";
        if (o.have_second) {
            o2.n_set = o.n_set2;
            memcpy(o2.set_vr, o.set2_vr, sizeof o.set2_vr);
            memcpy(o2.set_val, o.set2_val, sizeof o.set2_val);
            o2.n_in = o.n_in2;
            memcpy(o2.in_vr, o.in2_vr, sizeof o.in2_vr);
            memcpy(o2.in_val, o.in2_val, sizeof o.in2_val);
        }
        host_setup(&h2, &o2, &api, o.input_csv ? &table : NULL);
        host_exit(mode_interleave(&h, &h2) ? 0 : 3);
    }

    if (!strcmp(o.mode, "badstep")) {
        double defaults[2];
        const double *steps = o.bad_steps;
        size_t k, nb = o.n_bad;
        if (nb == 0) { defaults[0] = 0.0; defaults[1] = -fabs(o.step); steps = defaults; nb = 2; }
        for (k = 0; k < nb; k++) {
            fmi2Status s;
            char name[64];
            instantiate(&h);
            initialize(&h);
            h.log.n_messages = 0;
            h.log.worst_status = 0;
            h.log.last_message[0] = '\0';
            apply_inputs(&h, o.start, "fmi2SetReal(inputs)");
            s = api.DoStep(h.c, o.start, steps[k], fmi2True);
            snprintf(name, sizeof name, "badstep[%.17g]", steps[k]);
            /* rejected: anything but fmi2OK/fmi2Warning, with a message logged */
            ok &= report(name, s != fmi2OK && s != fmi2Warning && s != fmi2Pending && h.log.n_messages > 0,
                         "status=%s messages=%d worst_logged=%s last=\"%s\"", status_name((int)s),
                         h.log.n_messages, status_name(h.log.worst_status), h.log.last_message);
            api.FreeInstance(h.c);
            h.c = NULL;
        }
        host_exit(ok ? 0 : 3);
    }

    npoints = grid_size(&o);
    instantiate(&h);
    initialize(&h);

    if (!strcmp(o.mode, "simulate") || !strcmp(o.mode, "resume")) {
        int n, k = 0;
        size_t j;
        double *row = alloc_rows(1, nout), tk = o.start;
        if (!strcmp(o.mode, "resume")) {   /* continue from a serialized state at grid index k */
            fmi2FMUstate st = NULL;
            size_t size;
            fmi2Byte *bytes;
            if (!o.load_state) die("--mode resume needs --load-state FILE");
            require_state_api(&api, 1);
            k = (o.split >= 0 && o.split <= npoints) ? o.split : npoints / 2;
            tk = grid_time(&o, k, npoints);
            bytes = read_file_bytes(o.load_state, &size);
            check(api.DeSerializeFMUstate(h.c, bytes, size, &st), "fmi2DeSerializeFMUstate", tk);
            check(api.SetFMUstate(h.c, st), "fmi2SetFMUstate", tk);
            check(api.FreeFMUstate(h.c, &st), "fmi2FreeFMUstate", tk);
            free(bytes);
            if (o.dump_state) {            /* the state just set, serialized again by this binary */
                st = NULL;
                check(api.GetFMUstate(h.c, &st), "fmi2GetFMUstate", tk);
                check(api.SerializedFMUstateSize(h.c, st, &size), "fmi2SerializedFMUstateSize", tk);
                if (!(bytes = (fmi2Byte *)calloc(size + 1, 1))) die("out of memory");
                check(api.SerializeFMUstate(h.c, st, bytes, size), "fmi2SerializeFMUstate", tk);
                check(api.FreeFMUstate(h.c, &st), "fmi2FreeFMUstate", tk);
                write_file_bytes(o.dump_state, bytes, size);
                free(bytes);
            }
        }
        fprintf(out, "time");
        for (j = 0; j < nout; j++) fprintf(out, ",%u", o.out_vr[j]);
        fprintf(out, "\n");
        get_outputs(&h, tk, row);
        fprintf(out, "%.17g", tk);
        for (j = 0; j < nout; j++) fprintf(out, ",%.17g", row[j]);
        fprintf(out, "\n");
        for (n = k; n < npoints; n++) {
            double tn = grid_time(&o, n + 1, npoints);
            run_steps(&h, n, n + 1, npoints, row);
            fprintf(out, "%.17g", tn);
            for (j = 0; j < nout; j++) fprintf(out, ",%.17g", row[j]);
            fprintf(out, "\n");
        }
        check(api.Terminate(h.c), "fmi2Terminate", o.stop);
        api.FreeInstance(h.c);
        host_exit(0);
    } else if (!strcmp(o.mode, "state") || !strcmp(o.mode, "serialize")) {
        int serialize = !strcmp(o.mode, "serialize");
        int k = (o.split >= 0 && o.split <= npoints) ? o.split : npoints / 2;
        size_t nrest = (size_t)(npoints - k), d;
        double *a = alloc_rows(nrest, nout), *b = alloc_rows(nrest, nout);
        double *at_k = alloc_rows(1, nout), *restored = alloc_rows(1, nout);
        fmi2FMUstate st = NULL;
        fmi2Byte *bytes = NULL, *bytes2 = NULL;
        size_t size = 0, size2 = 0;
        double tk = grid_time(&o, k, npoints);

        require_state_api(&api, serialize);
        run_steps(&h, 0, k, npoints, NULL);
        get_outputs(&h, tk, at_k);
        check(api.GetFMUstate(h.c, &st), "fmi2GetFMUstate", tk);
        if (serialize) {
            check(api.SerializedFMUstateSize(h.c, st, &size), "fmi2SerializedFMUstateSize", tk);
            bytes = (fmi2Byte *)calloc(size + 1, 1);
            if (!bytes) die("out of memory");
            check(api.SerializeFMUstate(h.c, st, bytes, size), "fmi2SerializeFMUstate", tk);
            if (o.dump_state) write_file_bytes(o.dump_state, bytes, size);
            check(api.FreeFMUstate(h.c, &st), "fmi2FreeFMUstate", tk);
            st = NULL;
        }
        run_steps(&h, k, npoints, npoints, a);           /* first pass */
        if (serialize) {
            check(api.DeSerializeFMUstate(h.c, bytes, size, &st), "fmi2DeSerializeFMUstate", o.stop);
            check(api.SerializedFMUstateSize(h.c, st, &size2), "fmi2SerializedFMUstateSize", o.stop);
            bytes2 = (fmi2Byte *)calloc(size2 + 1, 1);
            if (!bytes2) die("out of memory");
            check(api.SerializeFMUstate(h.c, st, bytes2, size2), "fmi2SerializeFMUstate", o.stop);
            ok &= report("reserialize", size == size2 && memcmp(bytes, bytes2, size) == 0,
                         "size=%zu size_again=%zu", size, size2);
        }
        check(api.SetFMUstate(h.c, st), "fmi2SetFMUstate", tk);
        get_outputs(&h, tk, restored);
        d = first_difference(at_k, restored, nout);
        ok &= report("restored_outputs", d == nout, "t=%.17g first_difference=%zd", tk,
                     d == nout ? (ssize_t)-1 : (ssize_t)d);
        run_steps(&h, k, npoints, npoints, b);           /* second pass */
        d = first_difference(a, b, nrest * nout);
        ok &= report(serialize ? "serialize_roundtrip" : "state_roundtrip", d == nrest * nout,
                     "split=%d steps_after=%zu values=%zu first_difference=%zd bytes=%zu", k, nrest,
                     nrest * nout, d == nrest * nout ? (ssize_t)-1 : (ssize_t)d, size);
        check(api.FreeFMUstate(h.c, &st), "fmi2FreeFMUstate", o.stop);
        check(api.Terminate(h.c), "fmi2Terminate", o.stop);
        api.FreeInstance(h.c);
        free(bytes);
        free(bytes2);
        host_exit(ok ? 0 : 3);
    } else if (!strcmp(o.mode, "reset")) {
        size_t nrows = (size_t)npoints + 1, d;
        double *a = alloc_rows(nrows, nout), *b = alloc_rows(nrows, nout);
        get_outputs(&h, o.start, a);
        run_steps(&h, 0, npoints, npoints, a + nout);
        check(api.Terminate(h.c), "fmi2Terminate", o.stop);
        check(api.Reset(h.c), "fmi2Reset", o.stop);
        initialize(&h);
        get_outputs(&h, o.start, b);
        run_steps(&h, 0, npoints, npoints, b + nout);
        d = first_difference(a, b, nrows * nout);
        ok &= report("reset_rerun", d == nrows * nout, "points=%zu values=%zu first_difference=%zd",
                     nrows, nrows * nout, d == nrows * nout ? (ssize_t)-1 : (ssize_t)d);
        check(api.Terminate(h.c), "fmi2Terminate", o.stop);
        api.FreeInstance(h.c);
        host_exit(ok ? 0 : 3);
    }
    die("unknown mode '%s'", o.mode);
    return 1;
}
