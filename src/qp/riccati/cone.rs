//! The second-order cone of approach B's terminal region: its block of rows with the
//! Nesterov-Todd scaling, and the kernels of its Jordan algebra.

/// A second-order cone of the QP, `{(u_0, u_1): |u_1| <= u_0}` on rows `lo..lo + dim`, whose
/// entries all lie on one stage's columns (approach B's terminal region), with the Nesterov-Todd
/// scaling of the current iterate: `W s = W^-1 lambda_dual = lam`, W symmetric.
#[derive(Debug, Clone)]
pub(super) struct SocBlock {
    pub(super) lo: usize,
    pub(super) dim: usize,
    pub(super) stage: usize,
    /// The entries of row `lo + i` at `ptr[i]..ptr[i + 1]`: (global column, local column of the
    /// stage, nzval index), and their values (loaded once per solve).
    pub(super) ptr: Vec<usize>,
    pub(super) ent: Vec<(usize, usize, usize)>,
    pub(super) val: Vec<f64>,
    /// W, W^-1 and W^2 (dim x dim, row-major), lam = W s, and scratch: d = lam \ r_c and two
    /// vectors.
    pub(super) w: Vec<f64>,
    pub(super) winv: Vec<f64>,
    pub(super) w2: Vec<f64>,
    pub(super) lam: Vec<f64>,
    pub(super) d: Vec<f64>,
    pub(super) u: Vec<f64>,
    pub(super) v: Vec<f64>,
}

/// `u_0^2 - |u_1|^2` (positive inside the cone).
pub(super) fn soc_residual(u: &[f64]) -> f64 {
    u[0] * u[0] - u[1..].iter().map(|x| x * x).sum::<f64>()
}

/// `u_0 - |u_1|`: the smaller eigenvalue of u in the cone's Jordan algebra.
pub(super) fn soc_min_eig(u: &[f64]) -> f64 {
    u[0] - u[1..].iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// The largest alpha >= 0 (infinity if none) with `u + alpha du` in the cone, u inside it.
pub(super) fn soc_step(u: &[f64], du: &[f64]) -> f64 {
    let a = soc_residual(du);
    let b = 2.0 * (u[0] * du[0] - u[1..].iter().zip(&du[1..]).map(|(x, y)| x * y).sum::<f64>());
    let c = soc_residual(u).max(0.0);
    let disc = b * b - 4.0 * a * c;
    if (a > 0.0 && b > 0.0) || disc < 0.0 {
        return f64::INFINITY;
    }
    if a == 0.0 {
        return if b < 0.0 { -c / b } else { f64::INFINITY };
    }
    let t = -0.5 * (b + b.signum() * disc.sqrt());
    let mut best = f64::INFINITY;
    for r in [t / a, if t != 0.0 { c / t } else { f64::INFINITY }] {
        if r >= 0.0 && r < best {
            best = r;
        }
    }
    best
}

/// The Jordan product `u o v = (u'v, u_0 v_1 + v_0 u_1)`.
pub(super) fn jordan(u: &[f64], v: &[f64], out: &mut [f64]) {
    out[0] = u.iter().zip(v).map(|(x, y)| x * y).sum();
    for i in 1..u.len() {
        out[i] = u[0] * v[i] + v[0] * u[i];
    }
}

/// `x = lam \ r`, the solution of `lam o x = r` (lam inside the cone).
pub(super) fn arrow_solve(lam: &[f64], r: &[f64], x: &mut [f64]) {
    let dot: f64 = lam[1..].iter().zip(&r[1..]).map(|(a, b)| a * b).sum();
    x[0] = (lam[0] * r[0] - dot) / soc_residual(lam);
    for i in 1..lam.len() {
        x[i] = (r[i] - x[0] * lam[i]) / lam[0];
    }
}

/// `out = M x` for a dim x dim row-major M.
pub(super) fn mat_vec(m: &[f64], x: &[f64], out: &mut [f64]) {
    let dim = x.len();
    for (i, o) in out.iter_mut().enumerate() {
        *o = m[i * dim..(i + 1) * dim]
            .iter()
            .zip(x)
            .map(|(a, b)| a * b)
            .sum();
    }
}

impl SocBlock {
    /// The cone's rows.
    pub(super) fn rows(&self) -> std::ops::Range<usize> {
        self.lo..self.lo + self.dim
    }

    /// The Nesterov-Todd scaling at (s, y), both inside the cone (false otherwise), or the
    /// identity with lam = e (`unit`: the start problem).
    pub(super) fn scale(&mut self, s: &[f64], y: &[f64], unit: bool) -> bool {
        let dim = self.dim;
        if unit {
            for i in 0..dim {
                for j in 0..dim {
                    let e = f64::from(u8::from(i == j));
                    self.w[i * dim + j] = e;
                    self.winv[i * dim + j] = e;
                    self.w2[i * dim + j] = e;
                }
                self.lam[i] = f64::from(u8::from(i == 0));
            }
            return true;
        }
        let (sr, yr) = (soc_residual(s), soc_residual(y));
        if !(sr > 0.0 && yr > 0.0 && s[0] > 0.0 && y[0] > 0.0) {
            return false;
        }
        let (sn, yn) = (sr.sqrt(), yr.sqrt());
        let dot: f64 = s.iter().zip(y).map(|(a, b)| a * b).sum::<f64>() / (sn * yn);
        let gamma = (0.5 * (1.0 + dot)).sqrt();
        // w = (y / yn + J s / sn) / (2 gamma), eta = (yr / sr)^(1/4).
        let u = &mut self.u;
        u[0] = (y[0] / yn + s[0] / sn) / (2.0 * gamma);
        for i in 1..dim {
            u[i] = (y[i] / yn - s[i] / sn) / (2.0 * gamma);
        }
        let eta = (yn / sn).sqrt();
        let w0 = u[0];
        for i in 0..dim {
            for j in 0..dim {
                // W_bar = [[w0, w1'], [w1, I + w1 w1' / (1 + w0)]]
                let wb = if i == 0 && j == 0 {
                    w0
                } else if i == 0 {
                    u[j]
                } else if j == 0 {
                    u[i]
                } else {
                    f64::from(u8::from(i == j)) + u[i] * u[j] / (1.0 + w0)
                };
                // W^-1 = J W_bar J / eta
                let sign = if (i == 0) != (j == 0) { -1.0 } else { 1.0 };
                self.w[i * dim + j] = eta * wb;
                self.winv[i * dim + j] = sign * wb / eta;
            }
        }
        for i in 0..dim {
            for j in 0..dim {
                self.w2[i * dim + j] = (0..dim)
                    .map(|t| self.w[i * dim + t] * self.w[t * dim + j])
                    .sum();
            }
        }
        mat_vec(&self.w, s, &mut self.lam);
        self.w
            .iter()
            .chain(&self.winv)
            .chain(&self.w2)
            .chain(&self.lam)
            .all(|v| v.is_finite())
    }
}
