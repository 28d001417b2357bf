#define _POSIX_C_SOURCE 200809L
/*
 * test_motors.c -- a standalone driver of motors.c for tests (tests/test_native_motors.py).
 *
 *   test_motors dc|im [name=value ...] [cache=0]  < commands
 *   test_motors expm  < "n a11 a12 ... ann"       (prints e^A, row-major)
 *   test_motors repr v1 v2 ...                      (prints tc_py_repr of each)
 *
 * The parameters start at the FMU's start values; name=value overrides them (strtod: "nan",
 * "inf" work).  The first line printed is "valid" or "invalid <message>" (exit status 2).
 * Then one command per stdin line, fields separated by commas or blanks; each prints one line,
 * numbers as %.17g:
 *   dc: step t h w0 w_ref -> "ok i z" | "err <code> <message>"   (the state after the step)
 *       stepr t h w0 w0dot w_ref w_ref_dot -> the same with inputs linear over the step
 *       out t w0 w_ref    -> "out M0 i u w_set e"
 *       der t w0 w_ref w0dot -> "der di dz"
 *       mode z e g edot   -> "mode <0|1|2> sigma"
 *       ev t w0 w_ref     -> "ev k ind_1 .. ind_k"
 *       set i z           -> "set"
 *   im: step t h w0 -> "ok M" | "err <code> <message>";  out t w0 -> "out M0 s M_st";
 *       der t w0 -> "der dM";  set M -> "set"
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "motors.h"
#include "tc_expm.h"

#define MAXF 8

static int fields(char *line, char **cmd, double *v)
{
    int k = 0;
    char *tok, *save = NULL;
    for (tok = line; *tok; tok++)
        if (*tok == ',' || *tok == '\n' || *tok == '\r' || *tok == '\t') *tok = ' ';
    tok = strtok_r(line, " ", &save);
    if (!tok) return -1;
    *cmd = tok;
    while ((tok = strtok_r(NULL, " ", &save)) != NULL && k < MAXF) v[k++] = strtod(tok, NULL);
    return k;
}

static int set_param(const char *arg, const char *const *names, double *slots, int n, int *cache)
{
    const char *eq = strchr(arg, '=');
    int k;
    if (!eq) return -1;
    if (strncmp(arg, "cache", (size_t)(eq - arg)) == 0 && eq - arg == 5) {
        *cache = atoi(eq + 1);
        return 0;
    }
    for (k = 0; k < n; k++)
        if (strlen(names[k]) == (size_t)(eq - arg) && strncmp(arg, names[k], (size_t)(eq - arg)) == 0) {
            slots[k] = strtod(eq + 1, NULL);
            return 0;
        }
    return -1;
}

static int run_dc(int argc, char **argv)
{
    static const char *const names[] = {"R", "L", "kt", "Kp", "Ki", "U_max", "profile", "eps0",
                                        "tp", "tT", "w_const", "i_start", "z_start"};
    TcDcParams p;
    TcDcState x;
    TcDcCache *cache;
    double *slots[13], vals[13], v[MAXF];
    char line[512], msg[512], *cmd;
    int k, use_cache = 1;
    tc_dc_default_params(&p);
    slots[0] = &p.R; slots[1] = &p.L; slots[2] = &p.kt; slots[3] = &p.Kp; slots[4] = &p.Ki;
    slots[5] = &p.U_max; slots[6] = &p.profile; slots[7] = &p.eps0; slots[8] = &p.tp;
    slots[9] = &p.tT; slots[10] = &p.w_const; slots[11] = &p.i_start; slots[12] = &p.z_start;
    for (k = 0; k < 13; k++) vals[k] = *slots[k];
    for (k = 2; k < argc; k++)
        if (set_param(argv[k], names, vals, 13, &use_cache) != 0) {
            fprintf(stderr, "bad argument %s\n", argv[k]);
            return 1;
        }
    for (k = 0; k < 13; k++) *slots[k] = vals[k];
    if (tc_dc_validate(&p, msg, sizeof msg) != 0) {
        printf("invalid %s\n", msg);
        return 2;
    }
    printf("valid\n");
    cache = use_cache ? (TcDcCache *)malloc(sizeof *cache) : NULL;
    if (cache) tc_dc_cache_init(cache);
    tc_dc_init_state(&p, &x);
    while (fgets(line, sizeof line, stdin)) {
        int nf = fields(line, &cmd, v);
        if (nf < 0) continue;
        if (strcmp(cmd, "step") == 0 && nf == 4) {
            int rc = tc_dc_step(&p, cache, &x, v[0], v[1], v[2], v[3], msg, sizeof msg);
            if (rc) printf("err %d %s\n", rc, msg);
            else printf("ok %.17g %.17g\n", x.i, x.z);
        } else if (strcmp(cmd, "stepr") == 0 && nf == 6) {
            int rc = tc_dc_step_ramp(&p, cache, &x, v[0], v[1], v[2], v[3], v[4], v[5], msg, sizeof msg);
            if (rc) printf("err %d %s\n", rc, msg);
            else printf("ok %.17g %.17g\n", x.i, x.z);
        } else if (strcmp(cmd, "out") == 0 && nf == 3) {
            TcDcOutputs o;
            tc_dc_outputs(&p, &x, v[0], v[1], v[2], &o);
            printf("out %.17g %.17g %.17g %.17g %.17g\n", o.M0, o.i, o.u, o.w_set, o.e);
        } else if (strcmp(cmd, "der") == 0 && nf == 4) {
            double dx[TC_DC_NX];
            tc_dc_derivatives(&p, &x, v[0], v[1], v[2], v[3], dx);
            printf("der %.17g %.17g\n", dx[0], dx[1]);
        } else if (strcmp(cmd, "mode") == 0 && nf == 4) {
            double sigma;
            int m = tc_dc_mode(&p, v[0], v[1], v[2], v[3], &sigma);
            printf("mode %d %.17g\n", m, sigma);
        } else if (strcmp(cmd, "ev") == 0 && nf == 3) {
            double ind[TC_DC_N_EVENTS];
            int j, m = tc_dc_event_indicators(&p, &x, v[0], v[1], v[2], ind);
            printf("ev %d", m);
            for (j = 0; j < m; j++) printf(" %.17g", ind[j]);
            printf("\n");
        } else if (strcmp(cmd, "set") == 0 && nf == 2) {
            x.i = v[0];
            x.z = v[1];
            printf("set\n");
        } else {
            printf("bad command %s\n", cmd);
        }
    }
    free(cache);
    return 0;
}

static int run_im(int argc, char **argv)
{
    static const char *const names[] = {"M_k", "s_k", "w_sync", "T_e", "M_start"};
    TcImParams p;
    TcImState x;
    double vals[5], v[MAXF];
    char line[512], msg[512], *cmd;
    int k, unused = 1;
    tc_im_default_params(&p);
    vals[0] = p.M_k; vals[1] = p.s_k; vals[2] = p.w_sync; vals[3] = p.T_e; vals[4] = p.M_start;
    for (k = 2; k < argc; k++)
        if (set_param(argv[k], names, vals, 5, &unused) != 0) {
            fprintf(stderr, "bad argument %s\n", argv[k]);
            return 1;
        }
    p.M_k = vals[0]; p.s_k = vals[1]; p.w_sync = vals[2]; p.T_e = vals[3]; p.M_start = vals[4];
    if (tc_im_validate(&p, msg, sizeof msg) != 0) {
        printf("invalid %s\n", msg);
        return 2;
    }
    printf("valid\n");
    tc_im_init_state(&p, &x);
    while (fgets(line, sizeof line, stdin)) {
        int nf = fields(line, &cmd, v);
        if (nf < 0) continue;
        if (strcmp(cmd, "step") == 0 && nf == 3) {
            int rc = tc_im_step(&p, &x, v[0], v[1], v[2], msg, sizeof msg);
            if (rc) printf("err %d %s\n", rc, msg);
            else printf("ok %.17g\n", x.M);
        } else if (strcmp(cmd, "out") == 0 && nf == 2) {
            TcImOutputs o;
            tc_im_outputs(&p, &x, v[0], v[1], &o);
            printf("out %.17g %.17g %.17g\n", o.M0, o.s, o.M_st);
        } else if (strcmp(cmd, "der") == 0 && nf == 2) {
            double dx[TC_IM_NX];
            tc_im_derivatives(&p, &x, v[0], v[1], dx);
            printf("der %.17g\n", dx[0]);
        } else if (strcmp(cmd, "set") == 0 && nf == 1) {
            x.M = v[0];
            printf("set\n");
        } else {
            printf("bad command %s\n", cmd);
        }
    }
    return 0;
}

static int run_expm(void)
{
    int n, k, rc;
    double *A, *E, *work;
    int *piv;
    if (scanf("%d", &n) != 1 || n < 1 || n > 64) return 1;
    A = (double *)malloc(sizeof(double) * (size_t)n * (size_t)n * 10);
    piv = (int *)malloc(sizeof(int) * (size_t)n);
    if (!A || !piv) return 1;
    E = A + (size_t)n * n;
    work = E + (size_t)n * n;
    for (k = 0; k < n * n; k++)
        if (scanf("%lf", &A[k]) != 1) return 1;
    rc = tc_expm(n, A, E, work, piv);
    printf("%d\n", rc);
    for (k = 0; k < n * n; k++) printf("%.17g\n", E[k]);
    free(A);
    free(piv);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: test_motors dc|im|expm|repr ...\n");
        return 1;
    }
    if (strcmp(argv[1], "dc") == 0) return run_dc(argc, argv);
    if (strcmp(argv[1], "im") == 0) return run_im(argc, argv);
    if (strcmp(argv[1], "expm") == 0) return run_expm();
    if (strcmp(argv[1], "repr") == 0) {
        char buf[64];
        int k;
        for (k = 2; k < argc; k++) {
            tc_py_repr(strtod(argv[k], NULL), buf, sizeof buf);
            printf("%s\n", buf);
        }
        return 0;
    }
    fprintf(stderr, "unknown mode %s\n", argv[1]);
    return 1;
}
