/* The fast path of the built-in laws: twoarm_mj's reference loop in C, step for step.
 *
 *   terms()     twoarm_mj/loop/terms.py       H, C, J, J' (mj_fullM, mj_jacSite, mj_jacDot), F (Eq. 13)
 *   control()   twoarm_mj/loop/reference.py   sensing; the leader's computed torque (Eqs. 8-10) and
 *               twoarm_mj/laws/*.py           the follower's direct force law (Eqs. 15-17); limits
 *   check()     twoarm_mj/loop/divergence.py  the same codes in the same order
 *   aggregate() twoarm_mj/analysis/metrics.py the summary's metrics, streamed (batched runs), and
 *               twoarm_mj/analysis/lyapunov.py the along-run lambda_2 of Eq. 19
 * tm_run, the codes and the column groups are declared in layout.py (run.h is generated from it).
 * tests/test_native.py holds this loop to the reference to about 1e-11 (C and numpy round sums
 * differently); the inputs (desired motion, disturbances, sensor noise) come from Python in windows.
 *
 * Each control step starts with the position and velocity stages at the current state; the
 * laws read them; then step_from_vel() finishes mj_step from there (forward dynamics from the
 * acceleration stage, the checks, the integrator), so no stage is computed twice. With RK4 that
 * is mj_step with the torques held over its stages (a zero-order hold, as in the reference).
 */
#include <math.h>
#include <string.h>

#include <mujoco/mujoco.h>
#include <mujoco/mjbatch.h>

#include "run.h"

typedef struct {
  double Hb[9], Ha[9], Cb[3], Ca[3], Ja[9], Ja_dot[9], Jg[9], Jg_dot[9], F[3], F_dot[3];
} terms_t;

/* the loader's field-by-field check of tm_run against layout.py's ctypes side */
int tm_nfield(void) { return (int)(sizeof(TM_FIELDS) / sizeof(TM_FIELDS[0])); }
const char* tm_field(int i, int* offset, int* size, int* kind) {
  *offset = (int)TM_FIELDS[i].offset;
  *size = (int)TM_FIELDS[i].size;
  *kind = TM_FIELDS[i].kind;
  return TM_FIELDS[i].name;
}

static void mv(const double A[9], const double x[3], double y[3]) {
  for (int i = 0; i < 3; i++) y[i] = A[3*i]*x[0] + A[3*i+1]*x[1] + A[3*i+2]*x[2];
}

static void mtv(const double A[9], const double x[3], double y[3]) {  /* A^T x */
  for (int j = 0; j < 3; j++) y[j] = A[j]*x[0] + A[3+j]*x[1] + A[6+j]*x[2];
}

static double det3(const double A[9]) {  /* laws/linalg.py */
  double a = A[0], b = A[1], c = A[2], d = A[3], e = A[4], f = A[5], g = A[6], h = A[7], i = A[8];
  return a*(e*i - f*h) - b*(d*i - f*g) + c*(d*h - e*g);
}

static int solve3(const double A[9], const double y[3], double x[3]) {  /* laws/linalg.py */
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

static double nanmax_abs3(const double x[3]) {  /* numpy's max: NaN if any element is NaN */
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

/* Terms.update: the terms at the data's state (position and velocity stages done) */
static void terms(const mjModel* m, mjData* d, const tm_params* P, const double kpp[3], double rest_phi,
                  terms_t* t) {
  int nv = m->nv;
  mj_markStack(d);
  mjtNum* M = mj_stackAllocNum(d, nv*nv);
  mjtNum* jp = mj_stackAllocNum(d, 3*nv);
  mjtNum* jr = mj_stackAllocNum(d, 3*nv);
  mj_fullM(m, d, M);
  for (int i = 0; i < 3; i++) {
    for (int j = 0; j < 3; j++) {
      t->Hb[3*i + j] = M[(P->vb + i)*nv + P->vb + j];
      t->Ha[3*i + j] = M[(P->va + i)*nv + P->va + j];
    }
    t->Cb[i] = d->qfrc_bias[P->vb + i];
    t->Ca[i] = d->qfrc_bias[P->va + i];
  }
  const mjtNum* p_a = d->site_xpos + 3*P->site_a;
  const mjtNum* p_g = d->site_xpos + 3*P->site_g;
  mj_jacSite(m, d, jp, jr, P->site_a);
  planar(jp, jr, nv, P->va, t->Ja);
  mj_jacSite(m, d, jp, jr, P->site_g);
  planar(jp, jr, nv, P->vb, t->Jg);
  mj_jacDot(m, d, jp, jr, p_a, P->body_a);
  planar(jp, jr, nv, P->va, t->Ja_dot);
  mj_jacDot(m, d, jp, jr, p_g, P->body_g);
  planar(jp, jr, nv, P->vb, t->Jg_dot);
  mj_freeStack(d);
  t->F[0] = kpp[0] * (p_a[0] - p_g[0]);
  t->F[1] = kpp[1] * (p_a[1] - p_g[1]);
  t->F[2] = kpp[2] * (d->ten_length[P->ten_phi] - rest_phi);
  double va[3], vg[3];
  mv(t->Ja, d->qvel + P->va, va);
  mv(t->Jg, d->qvel + P->vb, vg);
  for (int i = 0; i < 3; i++) t->F_dot[i] = kpp[i] * (va[i] - vg[i]);
}

/* Terms.solve_leader / solve_follower: one arm's block of M^-1 y (M is block diagonal) */
static void solve_arm(const mjModel* m, mjData* d, int v0, const double y[3], double x[3]) {
  int nv = m->nv;
  mj_markStack(d);
  mjtNum* gen = mj_stackAllocNum(d, nv);
  mjtNum* acc = mj_stackAllocNum(d, nv);
  memset(gen, 0, nv*sizeof(mjtNum));
  for (int i = 0; i < 3; i++) gen[v0 + i] = y[i];
  mj_solveM(m, d, acc, gen, 1);
  for (int i = 0; i < 3; i++) x[i] = acc[v0 + i];
  mj_freeStack(d);
}

static int clip3(double tau[3], const double lim[3]) {  /* sensing.clip; NaN counts as clipped */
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
  double Fm[3], e[3], ed[3], u[3], react[3], a_ff[3], tau_b[3], tau_a[3], det;
  int sat_b, sat_a;
} step_t;

/* reference.run_reference, one control step: terms, sensing, both laws, limits */
static void control(const mjModel* m, mjData* d, tm_run* r, int k, step_t* s) {
  const tm_params* P = &r->par;
  const tm_inputs* I = &r->inp;
  int w = k - I->k0;
  terms_t ctl_;
  const terms_t* ctl = &s->plant;
  const mjModel* cm = m;
  mjData* cd = d;
  terms(m, d, P, P->kpp, P->rest_phi, &s->plant);
  if (P->controller_model) {  /* the controllers' model at the measured state */
    cm = P->controller_model;
    cd = P->controller_data;
    memcpy(cd->qpos, d->qpos, m->nq*sizeof(mjtNum));
    memcpy(cd->qvel, d->qvel, m->nv*sizeof(mjtNum));
    mj_fwdPosition(cm, cd);
    mj_fwdVelocity(cm, cd);
    terms(cm, cd, P, P->controller_kpp, P->controller_rest_phi, &ctl_);
    ctl = &ctl_;
  }
  /* sensing.ForceSensor.read */
  double Fdm[3];
  for (int i = 0; i < 3; i++) {
    s->Fm[i] = s->plant.F[i] + P->bias[i];
    if (I->noise) s->Fm[i] = s->Fm[i] + I->noise[3*w + i];
    Fdm[i] = ctl->F_dot[i];
  }
  if (P->alpha >= 0) {
    for (int i = 0; i < 3; i++) {
      if (!r->st.filt_set) {
        r->st.F_filt[i] = s->Fm[i];
        r->st.F_dot_filt[i] = Fdm[i];
      } else {
        r->st.F_filt[i] += P->alpha * (s->Fm[i] - r->st.F_filt[i]);
        r->st.F_dot_filt[i] += P->alpha * (Fdm[i] - r->st.F_dot_filt[i]);
      }
      s->Fm[i] = r->st.F_filt[i];
      Fdm[i] = r->st.F_dot_filt[i];
    }
    r->st.filt_set = 1;
  }
  /* leader: computed_torque.ComputedTorque, Eq. 8 */
  const double* q_b = d->qpos + P->qb;
  const double* qd_b = d->qvel + P->vb;
  const double* qd_a = d->qvel + P->va;
  double Hu[3];
  for (int i = 0; i < 3; i++) {
    s->e[i] = q_b[i] - I->q_des[3*w + i];
    s->ed[i] = qd_b[i] - I->qd_des[3*w + i];
    s->u[i] = I->qdd_des[3*w + i] - P->kdb[i]*s->ed[i] - P->kpb[i]*s->e[i];
  }
  mv(ctl->Hb, s->u, Hu);
  for (int i = 0; i < 3; i++) s->tau_b[i] = Hu[i] + ctl->Cb[i];
  /* follower: direct_force.DirectForce, Eq. 16, with its feed-forward */
  double gF[3], y[3], t1[3], t2[3];
  mtv(ctl->Jg, s->Fm, gF);
  solve_arm(cm, cd, P->vb, gF, s->react);  /* H_b*^-1 J_g^T F (Eq. 10) */
  if (P->follower_law == TM_PAPER) {
    mv(ctl->Jg, s->react, s->a_ff);
  } else {  /* J_g H_b*^-1 (tau_b - C_b* + J_g^T F) + J_g' q_b' */
    for (int i = 0; i < 3; i++) y[i] = s->tau_b[i] - ctl->Cb[i] + gF[i];
    solve_arm(cm, cd, P->vb, y, t2);
    mv(ctl->Jg, t2, t1);
    mv(ctl->Jg_dot, qd_b, t2);
    for (int i = 0; i < 3; i++) s->a_ff[i] = t1[i] + t2[i];
  }
  double x_acc[3];
  mv(ctl->Ja_dot, qd_a, t1);
  for (int i = 0; i < 3; i++) {
    double v = -P->kdf[i]*Fdm[i] - P->kpf[i]*s->Fm[i];
    x_acc[i] = v / P->controller_kpp[i] + s->a_ff[i] - t1[i];
  }
  if (solve3(ctl->Ja, x_acc, y)) {
    mv(ctl->Ha, y, t1);
    mtv(ctl->Ja, s->Fm, t2);
    for (int i = 0; i < 3; i++) s->tau_a[i] = t1[i] + t2[i] + ctl->Ca[i];
  } else {
    for (int i = 0; i < 3; i++) s->tau_a[i] = NAN;
  }
  s->det = det3(ctl->Ja) * P->det_scale;
  s->sat_b = clip3(s->tau_b, P->limit_b);
  s->sat_a = clip3(s->tau_a, P->limit_a);
}

/* divergence.check: the divergence code of this step's state, 0 if none */
static int check(const mjModel* m, const mjData* d, tm_run* r, const step_t* s) {
  const tm_params* P = &r->par;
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
  if (!(vel <= P->vmax && isfinite(qsum))) {
    if (isfinite(vel) && isfinite(qsum)) { code = TM_VELOCITY; value = vel; }
    else code = TM_NON_FINITE;
  } else if (!(force <= P->fmax)) {
    code = TM_FORCE; value = force;
  } else if (fabs(s->det) < P->det_tol || s->det * r->st.det0 < 0) {
    code = fabs(s->det) < P->det_tol ? TM_NEAR_SINGULAR : TM_CROSSED; value = s->det;
  } else if (!(isfinite(s->tau_b[0] + s->tau_b[1] + s->tau_b[2]) &&
               isfinite(s->tau_a[0] + s->tau_a[1] + s->tau_a[2]))) {
    code = TM_BAD_TORQUE;
  }
  if (code) { r->res.code = code; r->res.value = value; }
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

static void put3(double* row, int c, const double* x) { row[c] = x[0]; row[c + 1] = x[1]; row[c + 2] = x[2]; }

/* one row of the single run's trace; leader_pose_des and dist_* come from the window */
static void write_row(const mjData* d, const tm_run* r, const step_t* s, int k) {
  const tm_params* P = &r->par;
  double* row = r->inp.rows + (size_t)(k - r->inp.k0) * TM_NCOL;
  const mjtNum* p_o = d->site_xpos + 3*P->site_o;
  double x_b[3] = {p_o[0], p_o[1], P->yaw_b + (d->qpos[P->qb] + d->qpos[P->qb + 1] + d->qpos[P->qb + 2])};
  row[TM_COL_TIME] = r->inp.times[k - r->inp.k0];
  put3(row, TM_COL_FORCE, s->plant.F);
  put3(row, TM_COL_FORCE_DOT, s->plant.F_dot);
  put3(row, TM_COL_ERROR, s->e);
  put3(row, TM_COL_ERROR_DOT, s->ed);
  put3(row, TM_COL_LEADER_POSE, x_b);
  put3(row, TM_COL_TAU_LEADER, s->tau_b);
  put3(row, TM_COL_TAU_FOLLOWER, s->tau_a);
  put3(row, TM_COL_LEADER_Q, d->qpos + P->qb);
  put3(row, TM_COL_LEADER_QD, d->qvel + P->vb);
  put3(row, TM_COL_FOLLOWER_Q, d->qpos + P->qa);
  put3(row, TM_COL_FOLLOWER_QD, d->qvel + P->va);
  row[TM_COL_FOLLOWER_DET] = s->det;
  put3(row, TM_COL_FORCE_MEAS, s->Fm);
  row[TM_COL_SAT_LEADER] = s->sat_b;
  row[TM_COL_SAT_FOLLOWER] = s->sat_a;
}

static void warning_counts(const mjData* d, int out[TM_NWARN]) {
  for (int i = 0; i < TM_NWARN; i++) out[i] = d->warning[TM_WARNINGS[i]].number;
}

/* record the warnings MuJoCo raised since the counts in before; 1 if any */
static int watch_warnings(const mjData* d, tm_run* r, const int before[TM_NWARN]) {
  int any = 0;
  for (int i = 0; i < TM_NWARN; i++) {
    if (d->warning[TM_WARNINGS[i]].number > before[i]) {
      r->res.warned[i] = 1;
      r->res.warn_info[i] = d->warning[TM_WARNINGS[i]].lastinfo;
      any = 1;
    }
  }
  return any;
}

/* after row k is recorded: the checks, the physics step, MuJoCo's warnings; the divergence code */
static int finish_step(const mjModel* m, mjData* d, tm_run* r, const step_t* s, int k, const int before[TM_NWARN]) {
  const tm_params* P = &r->par;
  int w = k - r->inp.k0;
  r->st.k = k + 1;
  if (!r->st.det0_set) { r->st.det0 = s->det; r->st.det0_set = 1; }
  if (check(m, d, r, s)) return r->res.code;
  for (int i = 0; i < 3; i++) {
    d->ctrl[P->ctrl_b[i]] = s->tau_b[i] + (r->inp.dist_b ? r->inp.dist_b[3*w + i] : 0.0);
    d->ctrl[P->ctrl_a[i]] = s->tau_a[i] + (r->inp.dist_a ? r->inp.dist_a[3*w + i] : 0.0);
  }
  step_from_vel(m, d);
  for (int j = 1; j < P->nsub; j++) mj_step(m, d);
  if (watch_warnings(d, r, before)) return r->res.code = TM_MUJOCO_WARNING;  /* e.g. a zeroed bad ctrl */
  return 0;
}

/* Single run: control steps up to k1 (the window's end) or a divergence, rows into r->inp.rows.
 * Returns the divergence code (0: none); r->res.done counts the rows written. */
int tm_run_steps(const mjModel* m, mjData* d, tm_run* r, int k1) {
  int before[TM_NWARN];
  warning_counts(d, before);
  for (int k = r->st.k; k < k1; k++) {
    step_t s;
    stages_pos_vel(m, d);
    control(m, d, r, k, &s);
    write_row(d, r, &s, k);
    r->res.done = k + 1;
    if (finish_step(m, d, r, &s, k, before)) return r->res.code;
  }
  return 0;
}

/* lyapunov.estimate_lambda_2, streamed: ||Q - Q(t,0,0)|| / (||X|| + ||Y||) of row k */
static void lambda_row(const mjModel* m, mjData* d, tm_run* r, const step_t* s, int k) {
  const tm_params* P = &r->par;
  const terms_t* t = &s->plant;
  const double* qd_b = d->qvel + P->vb;
  int w = k - r->inp.k0;
  double q[6], t1[3], t2[3];
  double ur[3] = {s->u[0] + s->react[0], s->u[1] + s->react[1], s->u[2] + s->react[2]};
  mv(t->Jg, ur, t1);
  mv(t->Jg_dot, qd_b, t2);
  for (int i = 0; i < 3; i++) {
    q[i] = s->react[i];
    q[3 + i] = P->kpp[i] * (s->a_ff[i] - t1[i] - t2[i]);
  }
  if (r->inp.dist_b) {  /* the disturbances' share (error_system.py) */
    double hb[3], ha[3];
    solve_arm(m, d, P->vb, r->inp.dist_b + 3*w, hb);
    solve_arm(m, d, P->va, r->inp.dist_a + 3*w, ha);
    mv(t->Ja, ha, t1);
    mv(t->Jg, hb, t2);
    for (int i = 0; i < 3; i++) {
      q[i] += hb[i];
      q[3 + i] += P->kpp[i] * (t1[i] - t2[i]);
    }
  }
  double dq2 = 0.0;
  for (int i = 0; i < 6; i++) {
    double v = q[i] - r->inp.q0[6*(size_t)k + i];
    dq2 += v*v;
  }
  double scale = hypot(norm3(s->e), norm3(t->F)) + hypot(norm3(s->ed), norm3(t->F_dot));
  r->st.peak = fmax(r->st.peak, scale);
  double ratio = scale > P->noise_floor * r->st.peak ? sqrt(dq2) / scale : NAN;
  r->res.lambda_2 = fmax(r->res.lambda_2, ratio);
}

/* metrics.summarize, streamed: the aggregates of row k */
static void aggregate(const mjModel* m, mjData* d, tm_run* r, const step_t* s, int k) {
  const tm_params* P = &r->par;
  const double* q = r->inp.q_des + 3*(k - r->inp.k0);
  double f_norm = norm3(s->plant.F);
  double a1 = P->yaw_b + q[0], a2 = a1 + q[1], a3 = a2 + q[2];  /* kinematics.leader_object_pose */
  const double* l = P->lengths;
  double tip_x = P->origin_b[0] + l[0]*cos(a1) + l[1]*cos(a2) + l[2]*cos(a3);
  double tip_y = P->origin_b[1] + l[0]*sin(a1) + l[1]*sin(a2) + l[2]*sin(a3);
  const mjtNum* p_o = d->site_xpos + 3*P->site_o;
  double ex = p_o[0] - (tip_x + P->half_object*cos(a3));
  double ey = p_o[1] - (tip_y + P->half_object*sin(a3));
  double track = sqrt(ex*ex + ey*ey);
  tm_results* R = &r->res;
  R->max_f = fmax(R->max_f, f_norm);
  R->max_track = fmax(R->max_track, track);
  R->max_joint = fmax(R->max_joint, nanmax_abs3(s->e));
  if (!(f_norm <= P->force_band)) R->last_f = k;
  if (!(track <= P->position_band)) R->last_p = k;
  R->final_f = f_norm;
  R->final_track = track;
  if (r->inp.kept && k % P->trace_every == 0) {
    double* row = r->inp.kept + 8*(size_t)(k / P->trace_every);
    row[0] = k;
    put3(row, 1, s->plant.F);
    put3(row, 4, s->e);
    row[7] = track;
  }
  if (r->inp.q0) lambda_row(m, d, r, s, k);
  R->done = k + 1;
}

typedef struct {
  tm_run* runs;
  int k1;
} chunk_arg;

/* mjfBatchFunc: simulation sim's control steps up to k1, or to its divergence */
static void run_chunk(const mjModel* m, mjData* d, int sim, void* arg) {
  chunk_arg* a = (chunk_arg*)arg;
  tm_run* r = a->runs + sim;
  if (!r->st.alive) return;
  if (!r->st.started) {  /* LoopParams.initial_data */
    for (int i = 0; i < 3; i++) {
      d->qpos[r->par.qb + i] = r->par.q_start[i];
      d->qpos[r->par.qa + i] = r->par.q_init_a[i];
    }
    memset(d->qvel, 0, m->nv*sizeof(mjtNum));
    r->st.started = 1;
  }
  int before[TM_NWARN], k1 = a->k1 < r->par.steps ? a->k1 : r->par.steps;
  warning_counts(d, before);
  for (int k = r->st.k; k < k1; k++) {
    step_t s;
    stages_pos_vel(m, d);
    control(m, d, r, k, &s);
    if (s.sat_b || s.sat_a) r->res.saturated++;
    aggregate(m, d, r, &s, k);
    if (finish_step(m, d, r, &s, k, before)) { r->st.alive = 0; break; }
  }
  if (r->st.k >= r->par.steps) r->st.alive = 0;
}

/* Batched runs: every live simulation's control steps up to k1, on the batch's threads. */
int tm_batch_steps(mjBatch* b, tm_run* runs, int k1) {
  chunk_arg a = {runs, k1};
  return mjb_apply(b, NULL, 0, run_chunk, &a, 1);
}
