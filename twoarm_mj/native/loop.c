/* The closed loop of twoarm_mj.runner and twoarm_mj.batched in C: the same terms, laws,
 * sensor model, torque limits and divergence checks, without Python's per-call overhead.
 *
 * This file mirrors, line for line, the Python reference (notes/control-laws.md):
 *   terms()      twoarm_mj/dynamics.py   H, C, J, J' (mj_fullM, mj_jacSite, mj_jacDot), F (Eq. 13)
 *   control()    twoarm_mj/runner.py     leader Eqs. 8-10, follower Eqs. 15-17, sensing, limits
 *   check()      twoarm_mj/runner.py     _check, the same codes in the same order
 *   aggregate()  twoarm_mj/batched.py    per-point metrics and the streamed lambda_2 (Eq. 19)
 * tests/test_native.py holds the two to about 1e-11 (C and numpy round sums differently).
 * Built and loaded by twoarm_mj/native/__init__.py.
 *
 * Each control step starts with the position and velocity stages at the current state; the
 * laws read them; then step_from_vel() finishes mj_step from there (forward dynamics from the
 * acceleration stage, the checks, the integrator), so no stage is computed twice. With RK4 that
 * is what mj_step does after mjcb_control on its first stage, with the torques held over the
 * remaining stages (a zero-order hold, as in the Python loop).
 */
#include <math.h>
#include <string.h>

#include <mujoco/mujoco.h>
#include <mujoco/mjbatch.h>

enum { PAPER = 0, DECOUPLED = 1 };
enum { NON_FINITE = 1, VELOCITY, FORCE, NEAR_SINGULAR, CROSSED, BAD_TORQUE, MUJOCO_WARNING };  /* runner.py */
/* trace column groups written here; their first column comes from twoarm_mj.trace.col */
enum { C_TIME, C_F, C_FD, C_E, C_ED, C_POSE, C_TB, C_TA, C_QB, C_QDB, C_QA, C_QDA, C_DET, C_FM,
       C_SATB, C_SATA, NGROUP };
#define NWARN 4  /* mjWARN_BADQPOS, BADQVEL, BADQACC, BADCTRL, in runner.BAD_WARNINGS order */

typedef struct {           /* one run: its layout, parameters, inputs, loop state and results */
  /* layout (twoarm_mj.scene.SceneIndex); the controllers' model has the same */
  int qb, qa, vb, va, ctrl_b[3], ctrl_a[3];
  int site_a, site_g, site_o, body_a, body_g, ten_phi;
  /* plant: the true reading; belief: the controllers' K_pp and rest angle */
  double kpp[3], rest_phi, ckpp[3], crest_phi, yaw_b;
  /* laws */
  double kpb[3], kdb[3], kpf[3], kdf[3];
  int law, nsub, chunk_k0;
  /* reference: cubic from q_start to q_goal over move_time; times[k] = k T */
  double q_start[3], q_goal[3], q_init_a[3], move_time;
  /* sensing and actuation */
  double bias[3], alpha, lim_b[3], lim_a[3];
  /* divergence */
  double det_scale, vmax, fmax, det_tol;
  /* metrics (batched runs) */
  double lengths[3], origin_b[2], half_object, band, noise_floor;
  /* inputs, (chunk, 3) from step chunk_k0, or NULL; q0: (steps, 6) Q(t,0,0), or NULL */
  const double *dist_b, *dist_a, *noise, *times, *q0;
  /* the controllers' own model and data, or NULL: the plant's */
  const mjModel* cm;
  mjData* cd;
  /* trace (single runs): rows (steps, ncol) and group columns; decimated rows (batched) */
  double* rows;
  int ncol, col[NGROUP], trace_every;
  double* kept;            /* (ceil(steps / trace_every), 8): k, F, E, tracking; NaN if not alive */
  /* loop state */
  int k, started, det0_set, filt_set, alive;
  double det0, f[3], fd[3];
  /* results */
  int done, code, saturated, last_f, last_p, warned[NWARN], warn_info[NWARN];
  double value, max_f, max_track, max_joint, final_f, final_track, lambda_2, peak;
} tm_run;

typedef struct {
  double Hb[9], Ha[9], Cb[3], Ca[3], Ja[9], Jda[9], Jg[9], Jdg[9], F[3], Fd[3];
} terms_t;

int tm_sizeof_run(void) { return (int)sizeof(tm_run); }

static void mv(const double A[9], const double x[3], double y[3]) {
  for (int i = 0; i < 3; i++) y[i] = A[3*i]*x[0] + A[3*i+1]*x[1] + A[3*i+2]*x[2];
}

static void mtv(const double A[9], const double x[3], double y[3]) {  /* A^T x */
  for (int j = 0; j < 3; j++) y[j] = A[j]*x[0] + A[3+j]*x[1] + A[6+j]*x[2];
}

static double det3(const double A[9]) {  /* follower.det3 */
  double a = A[0], b = A[1], c = A[2], d = A[3], e = A[4], f = A[5], g = A[6], h = A[7], i = A[8];
  return a*(e*i - f*h) - b*(d*i - f*g) + c*(d*h - e*g);
}

static int solve3(const double A[9], const double y[3], double x[3]) {  /* follower.solve3 */
  double a = A[0], b = A[1], c = A[2], d = A[3], e = A[4], f = A[5], g = A[6], h = A[7], i = A[8];
  double c00 = e*i - f*h, c01 = f*g - d*i, c02 = d*h - e*g;
  double det = a*c00 + b*c01 + c*c02;
  if (det == 0.0 || det != det) return 0;
  x[0] = (c00*y[0] + (c*h - b*i)*y[1] + (b*f - c*e)*y[2]) / det;
  x[1] = (c01*y[0] + (a*i - c*g)*y[1] + (c*d - a*f)*y[2]) / det;
  x[2] = (c02*y[0] + (b*g - a*h)*y[1] + (a*e - b*d)*y[2]) / det;
  return 1;
}

static double norm3(const double x[3]) { return sqrt(x[0]*x[0] + x[1]*x[1] + x[2]*x[2]); }

/* numpy's max: NaN if any element is NaN */
static double nanmax_abs3(const double x[3]) {
  double m = fabs(x[0]);
  for (int i = 1; i < 3; i++) {
    double v = fabs(x[i]);
    if (v > m || v != v) m = v;
    if (m != m) return m;
  }
  return m;
}

static void planar(const mjtNum* jacp, const mjtNum* jacr, int nv, int v0, double J[9]) {
  for (int j = 0; j < 3; j++) {
    J[j] = jacp[v0 + j];
    J[3 + j] = jacp[nv + v0 + j];
    J[6 + j] = jacr[2*nv + v0 + j];
  }
}

/* dynamics.Terms.update: the terms at the data's state (position and velocity stages done) */
static void terms(const mjModel* m, mjData* d, const tm_run* p, const double kpp[3], double rest_phi,
                  terms_t* t) {
  int nv = m->nv;
  mj_markStack(d);
  mjtNum* M = mj_stackAllocNum(d, nv*nv);
  mjtNum* jp = mj_stackAllocNum(d, 3*nv);
  mjtNum* jr = mj_stackAllocNum(d, 3*nv);
  mj_fullM(m, d, M);
  for (int i = 0; i < 3; i++) {
    for (int j = 0; j < 3; j++) {
      t->Hb[3*i + j] = M[(p->vb + i)*nv + p->vb + j];
      t->Ha[3*i + j] = M[(p->va + i)*nv + p->va + j];
    }
    t->Cb[i] = d->qfrc_bias[p->vb + i];
    t->Ca[i] = d->qfrc_bias[p->va + i];
  }
  const mjtNum* p_a = d->site_xpos + 3*p->site_a;
  const mjtNum* p_g = d->site_xpos + 3*p->site_g;
  mj_jacSite(m, d, jp, jr, p->site_a);
  planar(jp, jr, nv, p->va, t->Ja);
  mj_jacSite(m, d, jp, jr, p->site_g);
  planar(jp, jr, nv, p->vb, t->Jg);
  mj_jacDot(m, d, jp, jr, p_a, p->body_a);
  planar(jp, jr, nv, p->va, t->Jda);
  mj_jacDot(m, d, jp, jr, p_g, p->body_g);
  planar(jp, jr, nv, p->vb, t->Jdg);
  mj_freeStack(d);
  t->F[0] = kpp[0] * (p_a[0] - p_g[0]);
  t->F[1] = kpp[1] * (p_a[1] - p_g[1]);
  t->F[2] = kpp[2] * (d->ten_length[p->ten_phi] - rest_phi);
  double va_[3], vg[3];
  mv(t->Ja, d->qvel + p->va, va_);
  mv(t->Jg, d->qvel + p->vb, vg);
  for (int i = 0; i < 3; i++) t->Fd[i] = kpp[i] * (va_[i] - vg[i]);
}

/* H_b*^-1 y_b and H_a^-1 y_a with MuJoCo's factorisation (M is block diagonal) */
static void solve_blocks(const mjModel* m, mjData* d, const tm_run* p, const double yb[3],
                         const double ya[3], double xb[3], double xa[3]) {
  int nv = m->nv;
  mj_markStack(d);
  mjtNum* gen = mj_stackAllocNum(d, nv);
  mjtNum* acc = mj_stackAllocNum(d, nv);
  memset(gen, 0, nv*sizeof(mjtNum));
  for (int i = 0; i < 3; i++) {
    gen[p->vb + i] = yb[i];
    if (ya) gen[p->va + i] = ya[i];
  }
  mj_solveM(m, d, acc, gen, 1);
  for (int i = 0; i < 3; i++) {
    xb[i] = acc[p->vb + i];
    if (xa) xa[i] = acc[p->va + i];
  }
  mj_freeStack(d);
}

/* trajectory.cubic at time t */
static void cubic(const tm_run* p, double t, double q[3], double qd[3], double qdd[3]) {
  double T = p->move_time, s = t / T;
  s = s < 0.0 ? 0.0 : (s > 1.0 ? 1.0 : s);
  int moving = t < T;
  for (int i = 0; i < 3; i++) {
    double dq = p->q_goal[i] - p->q_start[i];
    q[i] = p->q_start[i] + dq * (3*s*s - 2*s*s*s);
    qd[i] = moving ? dq * (6*s - 6*s*s) / T : 0.0;
    qdd[i] = moving ? dq * (6 - 12*s) / (T*T) : 0.0;
  }
}

static int clip3(double tau[3], const double lim[3]) {  /* np.clip; NaN counts as clipped */
  int n = 0;
  for (int i = 0; i < 3; i++) {
    double c = tau[i] > lim[i] ? lim[i] : (tau[i] < -lim[i] ? -lim[i] : tau[i]);
    n += c != tau[i];
    tau[i] = c;
  }
  return n;
}

typedef struct {  /* one control step's values */
  terms_t plant;
  double Fm[3], e[3], ed[3], u[3], react[3], a_ff[3], qd_des[3], q_des[3], tau_b[3], tau_a[3], det;
  int sat_b, sat_a;
} step_t;

/* runner.Simulation.run, one control step: terms, sensing, both laws, limits */
static void control(const mjModel* m, mjData* d, tm_run* p, int k, step_t* s) {
  terms_t ctl_;
  const terms_t* ctl = &s->plant;
  const mjModel* cm = m;
  mjData* cd = d;
  terms(m, d, p, p->kpp, p->rest_phi, &s->plant);
  if (p->cm) {  /* the controllers' model at the measured state */
    cm = p->cm;
    cd = p->cd;
    memcpy(cd->qpos, d->qpos, m->nq*sizeof(mjtNum));
    memcpy(cd->qvel, d->qvel, m->nv*sizeof(mjtNum));
    mj_fwdPosition(cm, cd);
    mj_fwdVelocity(cm, cd);
    terms(cm, cd, p, p->ckpp, p->crest_phi, &ctl_);
    ctl = &ctl_;
  }
  /* sensing.ForceSensor.read */
  double Fm[3], Fdm[3];
  int w = k - p->chunk_k0;
  for (int i = 0; i < 3; i++) {
    Fm[i] = s->plant.F[i] + p->bias[i];
    if (p->noise) Fm[i] = Fm[i] + p->noise[3*w + i];
    Fdm[i] = ctl->Fd[i];
  }
  if (p->alpha >= 0) {
    for (int i = 0; i < 3; i++) {
      if (!p->filt_set) {
        p->f[i] = Fm[i];
        p->fd[i] = Fdm[i];
      } else {
        p->f[i] += p->alpha * (Fm[i] - p->f[i]);
        p->fd[i] += p->alpha * (Fdm[i] - p->fd[i]);
      }
      Fm[i] = p->f[i];
      Fdm[i] = p->fd[i];
    }
    p->filt_set = 1;
  }
  memcpy(s->Fm, Fm, sizeof(Fm));
  double gb[3];
  mtv(ctl->Jg, Fm, gb);
  solve_blocks(cm, cd, p, gb, NULL, s->react, NULL);  /* H_b*^-1 J_g^T F (Eq. 10) */
  /* leader, Eq. 8 */
  double qdd_des[3], Hu[3];
  cubic(p, p->times[k], s->q_des, s->qd_des, qdd_des);
  const double* q_b = d->qpos + p->qb;
  const double* qd_b = d->qvel + p->vb;
  const double* qd_a = d->qvel + p->va;
  for (int i = 0; i < 3; i++) {
    s->e[i] = q_b[i] - s->q_des[i];
    s->ed[i] = qd_b[i] - s->qd_des[i];
    s->u[i] = qdd_des[i] - p->kdb[i]*s->ed[i] - p->kpb[i]*s->e[i];
  }
  mv(ctl->Hb, s->u, Hu);
  for (int i = 0; i < 3; i++) s->tau_b[i] = Hu[i] + ctl->Cb[i];
  s->det = det3(ctl->Ja) * p->det_scale;
  /* feed-forward, Eq. 16 */
  double t1[3], t2[3];
  if (p->law == PAPER) {
    mv(ctl->Jg, s->react, s->a_ff);
  } else {
    double ur[3] = {s->u[0] + s->react[0], s->u[1] + s->react[1], s->u[2] + s->react[2]};
    mv(ctl->Jg, ur, t1);
    mv(ctl->Jdg, qd_b, t2);
    for (int i = 0; i < 3; i++) s->a_ff[i] = t1[i] + t2[i];
  }
  /* follower, Eq. 16 */
  double x_acc[3], y[3];
  mv(ctl->Jda, qd_a, t1);
  for (int i = 0; i < 3; i++) {
    double v = -p->kdf[i]*Fdm[i] - p->kpf[i]*Fm[i];
    x_acc[i] = v / p->ckpp[i] + s->a_ff[i] - t1[i];
  }
  if (solve3(ctl->Ja, x_acc, y)) {
    mv(ctl->Ha, y, t1);
    mtv(ctl->Ja, Fm, t2);
    for (int i = 0; i < 3; i++) s->tau_a[i] = t1[i] + t2[i] + ctl->Ca[i];
  } else {
    for (int i = 0; i < 3; i++) s->tau_a[i] = NAN;
  }
  s->sat_b = clip3(s->tau_b, p->lim_b);
  s->sat_a = clip3(s->tau_a, p->lim_a);
}

/* runner._check: the divergence code of this step's state, 0 if none */
static int check(const mjModel* m, const mjData* d, tm_run* p, const step_t* s) {
  double vel = 0.0, qsum = 0.0;
  for (int i = 0; i < m->nv; i++) {
    double v = fabs(d->qvel[i]);
    if (v > vel || v != v) vel = v;
    if (vel != vel) break;
  }
  for (int i = 0; i < m->nq; i++) qsum += d->qpos[i];
  double force = nanmax_abs3(s->plant.F);
  int code = 0;
  double value = 0.0;
  if (!(vel <= p->vmax && isfinite(qsum))) {
    if (isfinite(vel) && isfinite(qsum)) { code = VELOCITY; value = vel; }
    else code = NON_FINITE;
  } else if (!(force <= p->fmax)) {
    code = FORCE; value = force;
  } else if (fabs(s->det) < p->det_tol || s->det * p->det0 < 0) {
    code = fabs(s->det) < p->det_tol ? NEAR_SINGULAR : CROSSED; value = s->det;
  } else if (!(isfinite(s->tau_b[0] + s->tau_b[1] + s->tau_b[2]) &&
               isfinite(s->tau_a[0] + s->tau_a[1] + s->tau_a[2]))) {
    code = BAD_TORQUE;
  }
  if (code) { p->code = code; p->value = value; }
  return code;
}

/* the position and velocity stages at the current state, as mj_step's mj_forward does them */
static void stages_pos_vel(const mjModel* m, mjData* d) {
  mj_checkPos(m, d);
  mj_checkVel(m, d);
  mj_fwdPosition(m, d);
  mj_sensorPos(m, d);
  if (m->opt.enableflags & mjENBL_ENERGY) mj_energyPos(m, d);
  mj_fwdVelocity(m, d);
  mj_sensorVel(m, d);
  if (m->opt.enableflags & mjENBL_ENERGY) mj_energyVel(m, d);
}

/* the rest of mj_step after stages_pos_vel */
static void step_from_vel(const mjModel* m, mjData* d) {
  mj_forwardSkip(m, d, mjSTAGE_VEL, 0);
  mj_checkAcc(m, d);
  if (m->opt.enableflags & mjENBL_FWDINV) mj_compareFwdInv(m, d);
  switch (m->opt.integrator) {
    case mjINT_EULER: mj_Euler(m, d); break;
    case mjINT_RK4: mj_RungeKutta(m, d, 4); break;
    default: mj_implicit(m, d); break;
  }
}

/* exposed for the test that step_from_vel after stages_pos_vel is mj_step, bit for bit */
void tm_split_step(const mjModel* m, mjData* d) {
  stages_pos_vel(m, d);
  step_from_vel(m, d);
}

static void actuate(const mjModel* m, mjData* d, tm_run* p, const step_t* s, int k) {
  int w = k - p->chunk_k0;
  for (int i = 0; i < 3; i++) {
    d->ctrl[p->ctrl_b[i]] = s->tau_b[i] + (p->dist_b ? p->dist_b[3*w + i] : 0.0);
    d->ctrl[p->ctrl_a[i]] = s->tau_a[i] + (p->dist_a ? p->dist_a[3*w + i] : 0.0);
  }
  step_from_vel(m, d);
  for (int j = 1; j < p->nsub; j++) mj_step(m, d);
}

static void put3(double* row, int c, const double* x) { row[c] = x[0]; row[c + 1] = x[1]; row[c + 2] = x[2]; }

/* one row of the single run's trace (runner.py); leader_pose_des and dist_* are filled later */
static void write_row(const mjData* d, const tm_run* p, const step_t* s, int k) {
  double* row = p->rows + (size_t)k * p->ncol;
  const int* c = p->col;
  const mjtNum* p_o = d->site_xpos + 3*p->site_o;
  double x_b[3] = {p_o[0], p_o[1], p->yaw_b + (d->qpos[p->qb] + d->qpos[p->qb + 1] + d->qpos[p->qb + 2])};
  row[c[C_TIME]] = p->times[k];
  put3(row, c[C_F], s->plant.F);
  put3(row, c[C_FD], s->plant.Fd);
  put3(row, c[C_E], s->e);
  put3(row, c[C_ED], s->ed);
  put3(row, c[C_POSE], x_b);
  put3(row, c[C_TB], s->tau_b);
  put3(row, c[C_TA], s->tau_a);
  put3(row, c[C_QB], d->qpos + p->qb);
  put3(row, c[C_QDB], d->qvel + p->vb);
  put3(row, c[C_QA], d->qpos + p->qa);
  put3(row, c[C_QDA], d->qvel + p->va);
  row[c[C_DET]] = s->det;
  put3(row, c[C_FM], s->Fm);
  row[c[C_SATB]] = s->sat_b;
  row[c[C_SATA]] = s->sat_a;
}

static const int WARNINGS[NWARN] = {mjWARN_BADQPOS, mjWARN_BADQVEL, mjWARN_BADQACC, mjWARN_BADCTRL};

/* record the bad-state warnings MuJoCo raised since the counts in before; 1 if any */
static int watch_warnings(const mjData* d, tm_run* p, const int before[NWARN]) {
  int any = 0;
  for (int i = 0; i < NWARN; i++) {
    if (d->warning[WARNINGS[i]].number > before[i]) {
      p->warned[i] = 1;
      p->warn_info[i] = d->warning[WARNINGS[i]].lastinfo;
      any = 1;
    }
  }
  return any;
}

static void warning_counts(const mjData* d, int out[NWARN]) {
  for (int i = 0; i < NWARN; i++) out[i] = d->warning[WARNINGS[i]].number;
}

/* after row k is recorded: the checks, the physics step, MuJoCo's warnings; the divergence code */
static int finish_step(const mjModel* m, mjData* d, tm_run* p, const step_t* s, int k,
                       const int before[NWARN]) {
  p->k = k + 1;
  if (!p->det0_set) { p->det0 = s->det; p->det0_set = 1; }
  if (check(m, d, p, s)) return p->code;
  actuate(m, d, p, s, k);
  if (watch_warnings(d, p, before)) return p->code = MUJOCO_WARNING;  /* e.g. a zeroed bad ctrl */
  return 0;
}

/* Single run: control steps k .. k1 - 1 (or to a divergence) with the trace in p->rows.
 * Returns the divergence code (0: none); p->done counts the rows written. */
int tm_run_steps(const mjModel* m, mjData* d, tm_run* p, int k1) {
  int before[NWARN];
  warning_counts(d, before);
  for (int k = p->k; k < k1; k++) {
    step_t s;
    stages_pos_vel(m, d);
    control(m, d, p, k, &s);
    write_row(d, p, &s, k);
    p->done = k + 1;
    if (finish_step(m, d, p, &s, k, before)) return p->code;
  }
  return 0;
}

/* batched.BatchedRun: the streamed lambda_2 of row k (exact points with Q(t,0,0) given) */
static void lambda_row(const mjModel* m, mjData* d, tm_run* p, const step_t* s, int k) {
  const terms_t* t = &s->plant;
  const double* qd_b = d->qvel + p->vb;
  double q[6], t1[3], t2[3];
  double ur[3] = {s->u[0] + s->react[0], s->u[1] + s->react[1], s->u[2] + s->react[2]};
  mv(t->Jg, ur, t1);
  mv(t->Jdg, qd_b, t2);
  for (int i = 0; i < 3; i++) {
    q[i] = s->react[i];
    q[3 + i] = p->kpp[i] * (s->a_ff[i] - t1[i] - t2[i]);
  }
  if (p->dist_b) {  /* the disturbances' share (notes/control-laws.md) */
    int w = k - p->chunk_k0;
    double hb[3], ha[3];
    solve_blocks(m, d, p, p->dist_b + 3*w, p->dist_a + 3*w, hb, ha);
    mv(t->Ja, ha, t1);
    mv(t->Jg, hb, t2);
    for (int i = 0; i < 3; i++) {
      q[i] += hb[i];
      q[3 + i] += p->kpp[i] * (t1[i] - t2[i]);
    }
  }
  double dq2 = 0.0;
  for (int i = 0; i < 6; i++) {
    double v = q[i] - p->q0[6*(size_t)k + i];
    dq2 += v*v;
  }
  double scale = hypot(norm3(s->e), norm3(t->F)) + hypot(norm3(s->ed), norm3(t->Fd));
  p->peak = fmax(p->peak, scale);
  double ratio = scale > p->noise_floor * p->peak ? sqrt(dq2) / scale : NAN;
  p->lambda_2 = fmax(p->lambda_2, ratio);
}

/* batched.BatchedRun.run, the aggregates of row k */
static void aggregate(const mjModel* m, mjData* d, tm_run* p, const step_t* s, int k) {
  double f_norm = norm3(s->plant.F);
  double a1 = p->yaw_b + s->q_des[0], a2 = a1 + s->q_des[1], a3 = a2 + s->q_des[2];
  const double* l = p->lengths;
  double tip_x = p->origin_b[0] + l[0]*cos(a1) + l[1]*cos(a2) + l[2]*cos(a3);
  double tip_y = p->origin_b[1] + l[0]*sin(a1) + l[1]*sin(a2) + l[2]*sin(a3);
  const mjtNum* p_o = d->site_xpos + 3*p->site_o;
  double ex = p_o[0] - (tip_x + p->half_object*cos(a3));
  double ey = p_o[1] - (tip_y + p->half_object*sin(a3));
  double track = sqrt(ex*ex + ey*ey);
  p->max_f = fmax(p->max_f, f_norm);
  p->max_track = fmax(p->max_track, track);
  p->max_joint = fmax(p->max_joint, nanmax_abs3(s->e));
  if (!(f_norm <= p->band)) p->last_f = k;
  if (!(track <= 1e-3)) p->last_p = k;  /* metrics.POSITION_BAND */
  p->final_f = f_norm;
  p->final_track = track;
  if (p->kept && k % p->trace_every == 0) {
    double* r = p->kept + 8*(size_t)(k / p->trace_every);
    r[0] = k;
    put3(r, 1, s->plant.F);
    put3(r, 4, s->e);
    r[7] = track;
  }
  if (p->q0) lambda_row(m, d, p, s, k);
  p->done = k + 1;
}

typedef struct {
  tm_run* runs;
  int k1;
} chunk_arg;

/* mjfBatchFunc: simulation sim's control steps up to k1, or to its divergence */
static void run_chunk(const mjModel* m, mjData* d, int sim, void* arg) {
  chunk_arg* a = (chunk_arg*)arg;
  tm_run* p = a->runs + sim;
  if (!p->alive) return;
  if (!p->started) {  /* the initial state of runner.Simulation */
    for (int i = 0; i < 3; i++) {
      d->qpos[p->qb + i] = p->q_start[i];
      d->qpos[p->qa + i] = p->q_init_a[i];
    }
    memset(d->qvel, 0, m->nv*sizeof(mjtNum));
    p->started = 1;
  }
  int before[NWARN];
  warning_counts(d, before);
  for (int k = p->k; k < a->k1; k++) {
    step_t s;
    stages_pos_vel(m, d);
    control(m, d, p, k, &s);
    if (s.sat_b || s.sat_a) p->saturated++;
    aggregate(m, d, p, &s, k);
    if (finish_step(m, d, p, &s, k, before)) { p->alive = 0; break; }
  }
}

/* Batched runs: every live simulation's control steps up to k1, on the batch's threads. */
int tm_batch_steps(mjBatch* b, tm_run* runs, int k1) {
  chunk_arg a = {runs, k1};
  return mjb_apply(b, NULL, 0, run_chunk, &a, 1);
}
