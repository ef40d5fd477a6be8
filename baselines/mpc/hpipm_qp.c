/* The real-time iteration's stage-wise QP handed to HPIPM (baselines/mpc/ocp_qp.py).
 *
 * One problem size per handle: N stages with inputs, nx[k], nu[k], nbu[k] input bounds, ng[k]
 * general constraints, all of them soft (ns[k] = ng[k]).  The data of every stage comes in
 * stacked, column-major blocks of fixed size (nxm states, num inputs, ngm rows per stage), as the
 * mapped CasADi stage function writes them; a stage with fewer states or inputs reads the leading
 * part of its block (HPIPM's setters read nx[k] x nx[k], etc., with the block's leading dimension
 * passed through the block sizes below).  Everything is allocated once, in usv_qp_new.
 */
#include <stdlib.h>
#include <string.h>

#include "hpipm_d_ocp_qp.h"
#include "hpipm_d_ocp_qp_dim.h"
#include "hpipm_d_ocp_qp_ipm.h"
#include "hpipm_d_ocp_qp_sol.h"

typedef struct {
    int N, nxm, num, ngm;
    int *nx, *nu, *nbu, *ng, *ns;
    struct d_ocp_qp_dim dim;
    struct d_ocp_qp qp;
    struct d_ocp_qp_sol sol;
    struct d_ocp_qp_ipm_arg arg;
    struct d_ocp_qp_ipm_ws ws;
    void *mem[5];
    double *scratch;
} usv_qp;

void usv_qp_free(usv_qp *h) {
    if (!h) return;
    for (int i = 0; i < 5; i++) free(h->mem[i]);
    free(h->nx);
    free(h->scratch);
    free(h);
}

/* mode: 0 speed_abs, 1 speed, 2 balance, 3 robust. */
usv_qp *usv_qp_new(int N, const int *nx, const int *nu, const int *nbu, const int *ng, int nxm, int num, int ngm,
                   int mode, int iter_max, double tol, double mu0, int warm_start) {
    usv_qp *h = calloc(1, sizeof(usv_qp));
    if (!h) return NULL;
    h->N = N;
    h->nxm = nxm;
    h->num = num;
    h->ngm = ngm;
    h->nx = calloc(6 * (N + 1), sizeof(int));
    h->scratch = calloc(nxm * nxm + 16, sizeof(double));
    if (!h->nx || !h->scratch) { usv_qp_free(h); return NULL; }
    h->nu = h->nx + (N + 1);
    h->nbu = h->nu + (N + 1);
    h->ng = h->nbu + (N + 1);
    h->ns = h->ng + (N + 1);
    int *nbx = h->ns + (N + 1);
    for (int k = 0; k <= N; k++) {
        h->nx[k] = nx[k]; h->nu[k] = nu[k]; h->nbu[k] = nbu[k]; h->ng[k] = ng[k]; h->ns[k] = ng[k]; nbx[k] = 0;
    }
    h->mem[0] = malloc(d_ocp_qp_dim_memsize(N));
    if (!h->mem[0]) { usv_qp_free(h); return NULL; }
    d_ocp_qp_dim_create(N, &h->dim, h->mem[0]);
    d_ocp_qp_dim_set_all(h->nx, h->nu, nbx, h->nbu, h->ng, h->ns, &h->dim);
    h->mem[1] = malloc(d_ocp_qp_memsize(&h->dim));
    h->mem[2] = malloc(d_ocp_qp_sol_memsize(&h->dim));
    h->mem[3] = malloc(d_ocp_qp_ipm_arg_memsize(&h->dim));
    if (!h->mem[1] || !h->mem[2] || !h->mem[3]) { usv_qp_free(h); return NULL; }
    d_ocp_qp_create(&h->dim, &h->qp, h->mem[1]);
    d_ocp_qp_sol_create(&h->dim, &h->sol, h->mem[2]);
    d_ocp_qp_ipm_arg_create(&h->dim, &h->arg, h->mem[3]);
    d_ocp_qp_ipm_arg_set_default((enum hpipm_mode)mode, &h->arg);
    d_ocp_qp_ipm_arg_set_iter_max(&iter_max, &h->arg);
    d_ocp_qp_ipm_arg_set_tol_stat(&tol, &h->arg);
    d_ocp_qp_ipm_arg_set_tol_eq(&tol, &h->arg);
    d_ocp_qp_ipm_arg_set_tol_ineq(&tol, &h->arg);
    d_ocp_qp_ipm_arg_set_tol_comp(&tol, &h->arg);
    if (mu0 > 0) d_ocp_qp_ipm_arg_set_mu0(&mu0, &h->arg);
    d_ocp_qp_ipm_arg_set_warm_start(&warm_start, &h->arg);
    h->mem[4] = malloc(d_ocp_qp_ipm_ws_memsize(&h->dim, &h->arg));
    if (!h->mem[4]) { usv_qp_free(h); return NULL; }
    d_ocp_qp_ipm_ws_create(&h->dim, &h->arg, &h->ws, h->mem[4]);
    /* The fixed parts: which inputs are bounded, which constraints are soft, slacks >= 0. */
    int idx[64];
    double zero[64];
    memset(zero, 0, sizeof(zero));
    for (int k = 0; k <= N; k++) {
        for (int i = 0; i < nbu[k]; i++) idx[i] = i;
        if (nbu[k] > 0) d_ocp_qp_set_idxbu(k, idx, &h->qp);
        for (int i = 0; i < ng[k]; i++) idx[i] = nbu[k] + i;
        if (ng[k] > 0) {
            d_ocp_qp_set_idxs(k, idx, &h->qp);
            d_ocp_qp_set_lls(k, zero, &h->qp);
            d_ocp_qp_set_lus(k, zero, &h->qp);
        }
    }
    return h;
}

/* Load one QP from the stacked blocks, solve it, and write the solution.  Returns HPIPM's status
 * (0 solved, 1 iteration limit, 2 minimal step, 3 NaN); *iter the IPM iterations. */
int usv_qp_solve(usv_qp *h, double *A, double *B, double *b, double *Q, double *S, double *R, double *q,
                 double *r, double *lbu, double *ubu, double *C, double *lg, double *ug, double *Z, double *zl,
                 double *zu, double *u, double *x, double *sl, double *su, int *iter) {
    const int N = h->N, m = h->nxm, p = h->num, g = h->ngm;
    double *tmp = h->scratch;
    for (int k = 0; k <= N; k++) {
        const int nx = h->nx[k], nu = h->nu[k];
        /* A block of nr x nc read from a column-major block of leading dimension ld. */
#define PACKED(dst, src, nr, nc, ld) \
        do { for (int j_ = 0; j_ < (nc); j_++) memcpy((dst) + j_ * (nr), (src) + j_ * (ld), (nr) * sizeof(double)); } while (0)
        if (k < N) {
            const int nx1 = h->nx[k + 1];
            if (nx > 0) { PACKED(tmp, A + k * m * m, nx1, nx, m); d_ocp_qp_set_A(k, tmp, &h->qp); }
            if (nu > 0) { PACKED(tmp, B + k * m * p, nx1, nu, m); d_ocp_qp_set_B(k, tmp, &h->qp); }
            d_ocp_qp_set_b(k, b + k * m, &h->qp);
        }
        if (nx > 0) {
            PACKED(tmp, Q + k * m * m, nx, nx, m); d_ocp_qp_set_Q(k, tmp, &h->qp);
            d_ocp_qp_set_q(k, q + k * m, &h->qp);
        }
        if (nu > 0) {
            PACKED(tmp, R + k * p * p, nu, nu, p); d_ocp_qp_set_R(k, tmp, &h->qp);
            d_ocp_qp_set_r(k, r + k * p, &h->qp);
            if (nx > 0) { PACKED(tmp, S + k * p * m, nu, nx, p); d_ocp_qp_set_S(k, tmp, &h->qp); }
        }
        if (h->nbu[k] > 0) {
            d_ocp_qp_set_lbu(k, lbu + k * p, &h->qp);
            d_ocp_qp_set_ubu(k, ubu + k * p, &h->qp);
        }
        if (h->ng[k] > 0) {
            const int ng = h->ng[k];
            if (nx > 0) { PACKED(tmp, C + k * g * m, ng, nx, g); d_ocp_qp_set_C(k, tmp, &h->qp); }
            if (nu > 0) { memset(tmp, 0, ng * nu * sizeof(double)); d_ocp_qp_set_D(k, tmp, &h->qp); }
            d_ocp_qp_set_lg(k, lg + k * g, &h->qp);
            d_ocp_qp_set_ug(k, ug + k * g, &h->qp);
            d_ocp_qp_set_Zl(k, Z + k * g, &h->qp);
            d_ocp_qp_set_Zu(k, Z + k * g, &h->qp);
            d_ocp_qp_set_zl(k, zl + k * g, &h->qp);
            d_ocp_qp_set_zu(k, zu + k * g, &h->qp);
        }
#undef PACKED
    }
    d_ocp_qp_ipm_solve(&h->qp, &h->sol, &h->arg, &h->ws);
    int status = -1;
    d_ocp_qp_ipm_get_status(&h->ws, &status);
    d_ocp_qp_ipm_get_iter(&h->ws, iter);
    for (int k = 0; k <= N; k++) {
        if (h->nu[k] > 0) d_ocp_qp_sol_get_u(k, &h->sol, u + k * p);
        if (h->nx[k] > 0) d_ocp_qp_sol_get_x(k, &h->sol, x + k * m);
        if (h->ng[k] > 0) {
            d_ocp_qp_sol_get_sl(k, &h->sol, sl + k * g);
            d_ocp_qp_sol_get_su(k, &h->sol, su + k * g);
        }
    }
    return status;
}
