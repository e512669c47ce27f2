/* ptac_dop853.c - see ptac_dop853.h: the DOP853 integrator of ptac_plant.c, moved here unchanged
 * but for its right-hand side (a function pointer) and the optional solout callback.
 *
 * The integrator is a port of DOP853 (E. Hairer, G. Wanner: Solving Ordinary Differential
 * Equations I, Springer 1993; the code dop853.f, and SciPy's C translation of it in
 * scipy/integrate/src/dop.c) as scipy.integrate.ode(...).set_integrator("dop853") runs it:
 * scalar tolerances (itol = 0), no dense output, nsteps = nmax, and SciPy's defaults
 * safe = 0.9, fac1 = dfactor = 0.3, fac2 = ifactor = 6, beta = 0, hmax = xend - x, the initial
 * step from HINIT, nstiff = 1000. The arithmetic is written in the order of the original, so that
 * the same decisions (accept, reject, the next h) are taken and the results agree with SciPy's to
 * the last bits when the same libm is used. With a solout (SciPy's set_solout, iout = 1) it is
 * called after every accepted step, before the last-step exit, as dop853.f calls SOLOUT.
 *
 * SciPy >= 1.17 runs its C translation (dop.c), which differs from dop853.f in two places:
 * a rejected step takes h / min(1/fac1, (1/fac1) / safe) (dop853.f: h / min(1/fac1, fac11 / safe),
 * fac11 = err**(1/8)), and uround = 2.220446049250313e-16 (dop853.f: 2.3e-16). This file follows
 * the SciPy that the Python FMUs run here (1.17); define PTAC_DOP853_FORTRAN to get dop853.f
 * (SciPy < 1.17).
 */
#include "ptac_dop853.h"

#include <math.h>
#include <stddef.h>

/* ------------------------------------------------------------------ DOP853 */
/* The coefficients of the method (dop853.f / dop.c, the dense-output ones left out). */
static const double c2    =  0.526001519587677318785587544488e-01;
static const double c3    =  0.789002279381515978178381316732e-01;
static const double c4    =  0.118350341907227396726757197510e+00;
static const double c5    =  0.281649658092772603273242802490e+00;
static const double c6    =  0.333333333333333333333333333333e+00;
static const double c7    =  0.25e+00;
static const double c8    =  0.307692307692307692307692307692e+00;
static const double c9    =  0.651282051282051282051282051282e+00;
static const double c10   =  0.6e+00;
static const double c11   =  0.857142857142857142857142857142e+00;
static const double b1    =  5.42937341165687622380535766363e-2;
static const double b6    =  4.45031289275240888144113950566e0;
static const double b7    =  1.89151789931450038304281599044e0;
static const double b8    = -5.8012039600105847814672114227e0;
static const double b9    =  3.1116436695781989440891606237e-1;
static const double b10   = -1.52160949662516078556178806805e-1;
static const double b11   =  2.01365400804030348374776537501e-1;
static const double b12   =  4.47106157277725905176885569043e-2;
static const double bhh1  =  0.244094488188976377952755905512e+00;
static const double bhh2  =  0.733846688281611857341361741547e+00;
static const double bhh3  =  0.220588235294117647058823529412e-01;
static const double er1   =  0.1312004499419488073250102996e-01;
static const double er6   = -0.1225156446376204440720569753e+01;
static const double er7   = -0.4957589496572501915214079952e+00;
static const double er8   =  0.1664377182454986536961530415e+01;
static const double er9   = -0.3503288487499736816886487290e+00;
static const double er10  =  0.3341791187130174790297318841e+00;
static const double er11  =  0.8192320648511571246570742613e-01;
static const double er12  = -0.2235530786388629525884427845e-01;
static const double a21   =  5.26001519587677318785587544488e-2;
static const double a31   =  1.97250569845378994544595329183e-2;
static const double a32   =  5.91751709536136983633785987549e-2;
static const double a41   =  2.95875854768068491816892993775e-2;
static const double a43   =  8.87627564304205475450678981324e-2;
static const double a51   =  2.41365134159266685502369798665e-1;
static const double a53   = -8.84549479328286085344864962717e-1;
static const double a54   =  9.24834003261792003115737966543e-1;
static const double a61   =  3.7037037037037037037037037037e-2;
static const double a64   =  1.70828608729473871279604482173e-1;
static const double a65   =  1.25467687566822425016691814123e-1;
static const double a71   =  3.7109375e-2;
static const double a74   =  1.70252211019544039314978060272e-1;
static const double a75   =  6.02165389804559606850219397283e-2;
static const double a76   = -1.7578125e-2;
static const double a81   =  3.70920001185047927108779319836e-2;
static const double a84   =  1.70383925712239993810214054705e-1;
static const double a85   =  1.07262030446373284651809199168e-1;
static const double a86   = -1.53194377486244017527936158236e-2;
static const double a87   =  8.27378916381402288758473766002e-3;
static const double a91   =  6.24110958716075717114429577812e-1;
static const double a94   = -3.36089262944694129406857109825e0;
static const double a95   = -8.68219346841726006818189891453e-1;
static const double a96   =  2.75920996994467083049415600797e1;
static const double a97   =  2.01540675504778934086186788979e1;
static const double a98   = -4.34898841810699588477366255144e1;
static const double a101  =  4.77662536438264365890433908527e-1;
static const double a104  = -2.48811461997166764192642586468e0;
static const double a105  = -5.90290826836842996371446475743e-1;
static const double a106  =  2.12300514481811942347288949897e1;
static const double a107  =  1.52792336328824235832596922938e1;
static const double a108  = -3.32882109689848629194453265587e1;
static const double a109  = -2.03312017085086261358222928593e-2;
static const double a111  = -9.3714243008598732571704021658e-1;
static const double a114  =  5.18637242884406370830023853209e0;
static const double a115  =  1.09143734899672957818500254654e0;
static const double a116  = -8.14978701074692612513997267357e0;
static const double a117  = -1.85200656599969598641566180701e1;
static const double a118  =  2.27394870993505042818970056734e1;
static const double a119  =  2.49360555267965238987089396762e0;
static const double a1110 = -3.0467644718982195003823669022e0;
static const double a121  =  2.27331014751653820792359768449e0;
static const double a124  = -1.05344954667372501984066689879e1;
static const double a125  = -2.00087205822486249909675718444e0;
static const double a126  = -1.79589318631187989172765950534e1;
static const double a127  =  2.79488845294199600508499808837e1;
static const double a128  = -2.85899827713502369474065508674e0;
static const double a129  = -8.87285693353062954433549289258e0;
static const double a1210 =  1.23605671757943030647266201528e1;
static const double a1211 =  6.43392746015763530355970484046e-1;

#ifdef PTAC_DOP853_FORTRAN
#define DOP_UROUND 2.3e-16 /* dop853.f */
#else
#define DOP_UROUND 2.220446049250313e-16 /* dop.c (SciPy >= 1.17) */
#endif

/* HINIT853 of dop853.f (hinit853 of dop.c), itol = 0: the initial step size from
 * h = 0.01 ||y0|| / ||f0||, one explicit Euler step and h**iord max(||f0||, ||f'||) = 0.01.
 * f0 = f(x, y) on entry; f1 and y1 are work arrays. */
static double dop_hinit(PtacDopRhs f, void *ctx, int n, double x, const double *y, double posneg, const double *f0, double *f1,
                        double *y1, int iord, double hmax, double atoli, double rtoli) {
    double dnf = 0.0, dny = 0.0, der2 = 0.0, h, h1, der12, sk;
    int i;
    for (i = 0; i < n; i++) {
        sk = atoli + rtoli * fabs(y[i]);
        dnf = dnf + pow(f0[i] / sk, 2.0);
        dny = dny + pow(y[i] / sk, 2.0);
    }
    if ((dnf <= 1.0e-10) || (dny <= 1.0e-10)) {
        h = 1.0e-6;
    } else {
        h = sqrt(dny / dnf) * 0.01;
    }
    h = fmin(h, hmax);
    h = copysign(h, posneg);
    for (i = 0; i < n; i++) y1[i] = y[i] + h * f0[i]; /* the explicit Euler step */
    f(ctx, n, x + h, y1, f1);
    for (i = 0; i < n; i++) { /* the second derivative of the solution */
        sk = atoli + rtoli * fabs(y[i]);
        der2 = der2 + pow((f1[i] - f0[i]) / sk, 2.0);
    }
    der2 = sqrt(der2) / h;
    der12 = fmax(fabs(der2), sqrt(dnf));
    if (der12 <= 1.0e-15) {
        h1 = fmax(1.0e-6, fabs(h) * 1.0e-3);
    } else {
        h1 = pow(0.01 / der12, 1.0 / iord);
    }
    h = fmin(fmin(100.0 * fabs(h), h1), hmax);
    return copysign(h, posneg);
}

/* DOP853 + DP86CO of dop853.f (dopri853 + dp86co of dop.c) as scipy.integrate.ode runs them
 * (see ptac_dop853.h): integrates y' = f(x, y) from *x to xend in place. */
int ptac_dop853(PtacDopRhs f, void *ctx, int n, double *x, double *y, double xend, double rtoli, double atoli,
                long nmax, PtacDopSolout solout, void *sctx) {
    return ptac_dop853_h0(f, ctx, n, x, y, xend, rtoli, atoli, nmax, solout, sctx, 0.0, 0.0);
}

int ptac_dop853_h0(PtacDopRhs f, void *ctx, int n, double *x, double *y, double xend, double rtoli, double atoli,
                   long nmax, PtacDopSolout solout, void *sctx, double h0, double hmax0) {
    /* the stages (dop.c's work array); zeroed for the compiler, every used entry is written first */
    double k1[PTAC_DOP_MAX_N] = {0.0}, k2[PTAC_DOP_MAX_N] = {0.0}, k3[PTAC_DOP_MAX_N] = {0.0};
    double k4[PTAC_DOP_MAX_N] = {0.0}, k5[PTAC_DOP_MAX_N] = {0.0}, k6[PTAC_DOP_MAX_N] = {0.0};
    double k7[PTAC_DOP_MAX_N] = {0.0}, k8[PTAC_DOP_MAX_N] = {0.0}, k9[PTAC_DOP_MAX_N] = {0.0};
    double k10[PTAC_DOP_MAX_N] = {0.0}, y1[PTAC_DOP_MAX_N] = {0.0};
    const double uround = DOP_UROUND, safe = 0.9, fac1 = 0.3, fac2 = 6.0, beta = 0.0;
    const long nstiff = 1000;
    const int iord = 8;
    double hmax = hmax0 != 0.0 ? hmax0 : xend - *x, h = h0; /* work(6) = max_step, work(7) = first_step */
    double facold, expo1, facc1, facc2, posneg, hlamb, hnew, fac, fac11, err, err2, deno, xph, sk, erri;
    double stnum, stden;
    long nstep = 0, naccept = 0;
    int i, iasti, nonsti = 0, last = 0, reject = 0;

    /* initialisations */
    facold = 1.0e-4;
    expo1 = 1.25e-1 - beta * 0.2;
    facc1 = 1.0 / fac1;
    facc2 = 1.0 / fac2;
    posneg = copysign(1.0, xend - *x);
    hlamb = 0.0;
    iasti = 0;
    f(ctx, n, *x, y, k1);
    hmax = fabs(hmax);
    if (h == 0.0) h = dop_hinit(f, ctx, n, *x, y, posneg, k1, k2, k3, iord, hmax, atoli, rtoli);

    for (;;) { /* the basic integration step */
        if (nstep > nmax) return -2;
        if (0.1 * fabs(h) <= fabs(*x) * uround) return -3;
        if ((*x + 1.01 * h - xend) * posneg > 0.0) {
            h = xend - *x;
            last = 1;
        }
        nstep += 1;

        /* the twelve stages (iout = 0: irtrn never >= 2, k1 is f(x, y) already) */
        for (i = 0; i < n; i++) y1[i] = y[i] + h * a21 * k1[i];
        f(ctx, n, *x + c2 * h, y1, k2);
        for (i = 0; i < n; i++) y1[i] = y[i] + h * (a31 * k1[i] + a32 * k2[i]);
        f(ctx, n, *x + c3 * h, y1, k3);
        for (i = 0; i < n; i++) y1[i] = y[i] + h * (a41 * k1[i] + a43 * k3[i]);
        f(ctx, n, *x + c4 * h, y1, k4);
        for (i = 0; i < n; i++) y1[i] = y[i] + h * (a51 * k1[i] + a53 * k3[i] + a54 * k4[i]);
        f(ctx, n, *x + c5 * h, y1, k5);
        for (i = 0; i < n; i++) y1[i] = y[i] + h * (a61 * k1[i] + a64 * k4[i] + a65 * k5[i]);
        f(ctx, n, *x + c6 * h, y1, k6);
        for (i = 0; i < n; i++) y1[i] = y[i] + h * (a71 * k1[i] + a74 * k4[i] + a75 * k5[i] + a76 * k6[i]);
        f(ctx, n, *x + c7 * h, y1, k7);
        for (i = 0; i < n; i++)
            y1[i] = y[i] + h * (a81 * k1[i] + a84 * k4[i] + a85 * k5[i] + a86 * k6[i] + a87 * k7[i]);
        f(ctx, n, *x + c8 * h, y1, k8);
        for (i = 0; i < n; i++)
            y1[i] = y[i] + h * (a91 * k1[i] + a94 * k4[i] + a95 * k5[i] + a96 * k6[i] + a97 * k7[i] + a98 * k8[i]);
        f(ctx, n, *x + c9 * h, y1, k9);
        for (i = 0; i < n; i++)
            y1[i] = y[i] + h * (a101 * k1[i] + a104 * k4[i] + a105 * k5[i] + a106 * k6[i] + a107 * k7[i] +
                                a108 * k8[i] + a109 * k9[i]);
        f(ctx, n, *x + c10 * h, y1, k10);
        for (i = 0; i < n; i++)
            y1[i] = y[i] + h * (a111 * k1[i] + a114 * k4[i] + a115 * k5[i] + a116 * k6[i] + a117 * k7[i] +
                                a118 * k8[i] + a119 * k9[i] + a1110 * k10[i]);
        f(ctx, n, *x + c11 * h, y1, k2);
        xph = *x + h;
        for (i = 0; i < n; i++)
            y1[i] = y[i] + h * (a121 * k1[i] + a124 * k4[i] + a125 * k5[i] + a126 * k6[i] + a127 * k7[i] +
                                a128 * k8[i] + a129 * k9[i] + a1210 * k10[i] + a1211 * k2[i]);
        f(ctx, n, xph, y1, k3);
        for (i = 0; i < n; i++) {
            k4[i] = b1 * k1[i] + b6 * k6[i] + b7 * k7[i] + b8 * k8[i] + b9 * k9[i] + b10 * k10[i] + b11 * k2[i] +
                    b12 * k3[i];
            k5[i] = y[i] + h * k4[i];
        }

        /* error estimation (the 5th- and 3rd-order embedded estimates) */
        err = 0.0;
        err2 = 0.0;
        for (i = 0; i < n; i++) {
            sk = atoli + rtoli * fmax(fabs(y[i]), fabs(k5[i]));
            erri = k4[i] - bhh1 * k1[i] - bhh2 * k9[i] - bhh3 * k3[i];
            err2 = err2 + pow(erri / sk, 2.0);
            erri = er1 * k1[i] + er6 * k6[i] + er7 * k7[i] + er8 * k8[i] + er9 * k9[i] + er10 * k10[i] +
                   er11 * k2[i] + er12 * k3[i];
            err = err + pow(erri / sk, 2.0);
        }
        deno = err + 0.01 * err2;
        if (deno <= 0.0) deno = 1.0;
        err = fabs(h) * err * sqrt(1.0 / (n * deno));

        /* computation of hnew: fac1 <= hnew / h <= fac2 (Lund stabilisation with beta) */
        fac11 = pow(err, expo1);
        fac = fac11 / pow(facold, beta);
        fac = fmax(facc2, fmin(facc1, fac / safe));
        hnew = h / fac;

        if (err <= 1.0) { /* the step is accepted */
            facold = fmax(err, 1.0e-4);
            naccept += 1;
            f(ctx, n, xph, k5, k4);
            if ((naccept % nstiff == 0) || (iasti > 0)) { /* stiffness detection */
                stnum = 0.0;
                stden = 0.0;
                for (i = 0; i < n; i++) {
                    stnum = stnum + pow(k4[i] - k3[i], 2.0);
                    stden = stden + pow(k5[i] - y1[i], 2.0);
                }
                if (stden > 0.0) hlamb = fabs(h) * sqrt(stnum / stden);
                if (hlamb > 6.1) {
                    nonsti = 0;
                    iasti += 1;
                    if (iasti == 15) return -4;
                } else {
                    nonsti += 1;
                    if (nonsti == 6) iasti = 0;
                }
            }
            for (i = 0; i < n; i++) {
                k1[i] = k4[i];
                y[i] = k5[i];
            }
            *x = xph;
            if (solout != NULL && solout(sctx, *x, y)) return 2; /* iout = 1: interrupted by solout */
            if (last) return 1;
            if (fabs(hnew) > hmax) hnew = posneg * hmax;
            if (reject) hnew = posneg * fmin(fabs(hnew), fabs(h));
            reject = 0;
        } else { /* the step is rejected */
#ifdef PTAC_DOP853_FORTRAN
            hnew = h / fmin(facc1, fac11 / safe);
#else
            hnew = h / fmin(facc1, facc1 / safe);
#endif
            reject = 1;
            last = 0;
        }
        h = hnew;
    }
}

