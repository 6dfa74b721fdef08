//! Forward-mode dual numbers, so that predicate losses written in rhai get exact
//! gradients with respect to an operator's continuous parameters θ.
//!
//! θ of an operator is a pose or part of one (position 3 + orientation ≤ 4, plus a
//! grasp offset or two), so [`MAX_DUAL_DIM`] = 8 tangent slots suffice and a dual
//! stays a fixed-size `Copy` value: no allocation per arithmetic operation in native
//! code. (Inside rhai every value is boxed in a `Dynamic`; that cost is the
//! interpreter's, not this type's.)
//!
//! Conventions at non-differentiable points (documented because losses hit them
//! exactly at their minima): `sqrt`, `pow(x, p<1)`, `abs`, `norm` at 0, `asin`/`acos`
//! at ±1, and
//! `min`/`max`/`clamp`/`relu` at their kinks use the derivative 0 or that of the
//! branch chosen, never ∞/NaN, so a loss that reaches 0 has gradient 0 there.
//!
//! The whole script API of [`Dual`] and [`DVec3`] is registered in one place each:
//! their [`CustomType::build`] impls; functions on plain numbers that scripts also
//! need (integer literals are not floats in rhai) are in [`register_dual_api`].

use std::ops::{Add, Div, Mul, Neg, Sub};

use rhai::{
    Array, CustomType, Dynamic, Engine, EvalAltResult, FLOAT, INT, NativeCallContext, TypeBuilder,
};

use crate::error::host_error;

/// Number of tangent slots in a [`Dual`]: the most parameters one loss can be
/// differentiated against (θ of one operator; a pose needs at most 7).
pub const MAX_DUAL_DIM: usize = 8;

/// A dual number `v + Σ dᵢ εᵢ`: a value and its partial derivatives with respect to
/// up to [`MAX_DUAL_DIM`] seed variables.
///
/// Invariant: `d[i] == 0` for `i >= n`; `n` is the number of seed variables the
/// value may depend on (the gradient's length), 0 for a constant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dual {
    /// Value.
    pub v: f64,
    /// Partial derivatives; only the first `n` can be non-zero.
    pub d: [f64; MAX_DUAL_DIM],
    /// Number of meaningful derivative slots.
    pub n: u8,
}

/// θ had more components than a [`Dual`] has tangent slots.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "θ has {got} parameters but dual numbers carry at most {MAX_DUAL_DIM} derivatives; \
     split the operator's parameters or raise MAX_DUAL_DIM in metatamp-script"
)]
pub struct TooManyParameters {
    /// Length of the θ that was given.
    pub got: usize,
}

/// Seed variables for θ: `θᵢ` with derivative `eᵢ`, each with `n = θ.len()`.
pub fn seed_duals(theta: &[f64]) -> Result<Vec<Dual>, TooManyParameters> {
    if theta.len() > MAX_DUAL_DIM {
        return Err(TooManyParameters { got: theta.len() });
    }
    let n = theta.len() as u8; // ≤ MAX_DUAL_DIM, checked above
    Ok(theta
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let mut d = [0.0; MAX_DUAL_DIM];
            d[i] = 1.0;
            Dual { v, d, n }
        })
        .collect())
}

impl Dual {
    /// A constant (all derivatives 0).
    pub const fn constant(v: f64) -> Self {
        Self {
            v,
            d: [0.0; MAX_DUAL_DIM],
            n: 0,
        }
    }

    /// The value.
    pub const fn value(&self) -> f64 {
        self.v
    }

    /// The gradient: derivatives with respect to the `n` seed variables.
    pub fn grad(&self) -> &[f64] {
        &self.d[..self.n as usize]
    }

    /// `f(self)` given `f` = `v` and `f'` = `dv` at `self.v`.
    #[inline]
    fn chain(self, v: f64, dv: f64) -> Self {
        let mut d = [0.0; MAX_DUAL_DIM];
        for (o, s) in d.iter_mut().zip(self.d.iter()) {
            *o = dv * s;
        }
        Self { v, d, n: self.n }
    }

    /// `f(a, b)` given its value and partials `∂f/∂a`, `∂f/∂b`.
    #[inline]
    fn chain2(a: Self, b: Self, v: f64, da: f64, db: f64) -> Self {
        let mut d = [0.0; MAX_DUAL_DIM];
        for ((o, x), y) in d.iter_mut().zip(a.d.iter()).zip(b.d.iter()) {
            *o = da * x + db * y;
        }
        Self {
            v,
            d,
            n: a.n.max(b.n),
        }
    }

    /// Square root; derivative 0 at 0 (see the module conventions).
    pub fn sqrt(self) -> Self {
        let r = self.v.sqrt();
        self.chain(r, if r > 0.0 { 0.5 / r } else { 0.0 })
    }
    /// Absolute value; derivative 0 at 0.
    pub fn abs(self) -> Self {
        let s = if self.v > 0.0 {
            1.0
        } else if self.v < 0.0 {
            -1.0
        } else {
            0.0
        };
        self.chain(self.v.abs(), s)
    }
    /// Sine.
    pub fn sin(self) -> Self {
        self.chain(self.v.sin(), self.v.cos())
    }
    /// Cosine.
    pub fn cos(self) -> Self {
        self.chain(self.v.cos(), -self.v.sin())
    }
    /// Tangent.
    pub fn tan(self) -> Self {
        let t = self.v.tan();
        self.chain(t, 1.0 + t * t)
    }
    /// Arc sine; derivative 0 at ±1 (see the module conventions).
    pub fn asin(self) -> Self {
        let c = 1.0 - self.v * self.v;
        self.chain(self.v.asin(), if c > 0.0 { 1.0 / c.sqrt() } else { 0.0 })
    }
    /// Arc cosine; derivative 0 at ±1 (see the module conventions).
    pub fn acos(self) -> Self {
        let c = 1.0 - self.v * self.v;
        self.chain(self.v.acos(), if c > 0.0 { -1.0 / c.sqrt() } else { 0.0 })
    }
    /// Arc tangent.
    pub fn atan(self) -> Self {
        self.chain(self.v.atan(), 1.0 / (1.0 + self.v * self.v))
    }
    /// Hyperbolic tangent (a smooth step).
    pub fn tanh(self) -> Self {
        let t = self.v.tanh();
        self.chain(t, 1.0 - t * t)
    }
    /// eˣ.
    pub fn exp(self) -> Self {
        let e = self.v.exp();
        self.chain(e, e)
    }
    /// Natural logarithm.
    pub fn ln(self) -> Self {
        self.chain(self.v.ln(), 1.0 / self.v)
    }
    /// `self²`.
    pub fn square(self) -> Self {
        self.chain(self.v * self.v, 2.0 * self.v)
    }
    /// `selfᵖ` for a constant exponent; derivative 0 at 0 when p < 1.
    pub fn powf(self, p: f64) -> Self {
        let v = self.v.powf(p);
        let dv = if p == 0.0 {
            0.0
        } else if self.v == 0.0 {
            if p == 1.0 { 1.0 } else { 0.0 }
        } else {
            p * self.v.powf(p - 1.0)
        };
        self.chain(v, dv)
    }
    /// `selfᵉ` for a dual exponent (`self > 0` for a finite derivative in `e`).
    pub fn pow(self, e: Self) -> Self {
        if e.n == 0 {
            return self.powf(e.v);
        }
        let v = self.v.powf(e.v);
        let da = if self.v == 0.0 {
            0.0
        } else {
            e.v * self.v.powf(e.v - 1.0)
        };
        let db = if v == 0.0 { 0.0 } else { v * self.v.ln() };
        Self::chain2(self, e, v, da, db)
    }
    /// `atan2(self, x)`: angle of the point (x, self); derivative 0 at the origin.
    pub fn atan2(self, x: Self) -> Self {
        let r2 = x.v * x.v + self.v * self.v;
        let (dy, dx) = if r2 > 0.0 {
            (x.v / r2, -self.v / r2)
        } else {
            (0.0, 0.0)
        };
        Self::chain2(self, x, self.v.atan2(x.v), dy, dx)
    }
    /// The smaller by value (ties pick `self`).
    pub fn min(self, o: Self) -> Self {
        if o.v < self.v { o } else { self }
    }
    /// The larger by value (ties pick `self`).
    pub fn max(self, o: Self) -> Self {
        if o.v > self.v { o } else { self }
    }
    /// `self` limited to `[lo, hi]`.
    pub fn clamp(self, lo: Self, hi: Self) -> Self {
        self.max(lo).min(hi)
    }
    /// `max(0, self)`, the hinge; derivative 0 at 0.
    pub fn relu(self) -> Self {
        if self.v > 0.0 {
            self
        } else {
            Self::constant(0.0)
        }
    }
    /// `sqrt(self² + eps²) − eps`: a smooth |x| that is 0 at 0.
    pub fn smooth_abs(self, eps: f64) -> Self {
        (self.square() + eps * eps).sqrt() - eps.abs()
    }
    /// `ln(1 + eˣ)`, a smooth hinge, computed without overflow.
    pub fn softplus(self) -> Self {
        let x = self.v;
        let v = x.max(0.0) + (-x.abs()).exp().ln_1p();
        let sigmoid = if x >= 0.0 {
            1.0 / (1.0 + (-x).exp())
        } else {
            x.exp() / (1.0 + x.exp())
        };
        self.chain(v, sigmoid)
    }
}

impl From<f64> for Dual {
    fn from(v: f64) -> Self {
        Self::constant(v)
    }
}

impl Add for Dual {
    type Output = Dual;
    fn add(self, o: Dual) -> Dual {
        Dual::chain2(self, o, self.v + o.v, 1.0, 1.0)
    }
}
impl Sub for Dual {
    type Output = Dual;
    fn sub(self, o: Dual) -> Dual {
        Dual::chain2(self, o, self.v - o.v, 1.0, -1.0)
    }
}
impl Mul for Dual {
    type Output = Dual;
    fn mul(self, o: Dual) -> Dual {
        Dual::chain2(self, o, self.v * o.v, o.v, self.v)
    }
}
impl Div for Dual {
    type Output = Dual;
    fn div(self, o: Dual) -> Dual {
        let q = self.v / o.v;
        Dual::chain2(self, o, q, 1.0 / o.v, -q / o.v)
    }
}
impl Neg for Dual {
    type Output = Dual;
    fn neg(self) -> Dual {
        self.chain(-self.v, -1.0)
    }
}
impl Add<f64> for Dual {
    type Output = Dual;
    fn add(self, o: f64) -> Dual {
        Dual {
            v: self.v + o,
            ..self
        }
    }
}
impl Sub<f64> for Dual {
    type Output = Dual;
    fn sub(self, o: f64) -> Dual {
        Dual {
            v: self.v - o,
            ..self
        }
    }
}
impl Mul<f64> for Dual {
    type Output = Dual;
    fn mul(self, o: f64) -> Dual {
        self.chain(self.v * o, o)
    }
}
impl Div<f64> for Dual {
    type Output = Dual;
    fn div(self, o: f64) -> Dual {
        self.chain(self.v / o, 1.0 / o)
    }
}
impl Add<Dual> for f64 {
    type Output = Dual;
    fn add(self, o: Dual) -> Dual {
        o + self
    }
}
impl Sub<Dual> for f64 {
    type Output = Dual;
    fn sub(self, o: Dual) -> Dual {
        -o + self
    }
}
impl Mul<Dual> for f64 {
    type Output = Dual;
    fn mul(self, o: Dual) -> Dual {
        o * self
    }
}
impl Div<Dual> for f64 {
    type Output = Dual;
    fn div(self, o: Dual) -> Dual {
        Dual::constant(self) / o
    }
}

/// A 3-vector of duals: positions and directions in losses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DVec3 {
    /// x component.
    pub x: Dual,
    /// y component.
    pub y: Dual,
    /// z component.
    pub z: Dual,
}

impl DVec3 {
    /// From three duals.
    pub const fn new(x: Dual, y: Dual, z: Dual) -> Self {
        Self { x, y, z }
    }
    /// A constant vector.
    pub const fn constant(v: [f64; 3]) -> Self {
        Self::new(
            Dual::constant(v[0]),
            Dual::constant(v[1]),
            Dual::constant(v[2]),
        )
    }
    /// Values of the components.
    pub const fn values(&self) -> [f64; 3] {
        [self.x.v, self.y.v, self.z.v]
    }
    /// Dot product.
    pub fn dot(self, o: Self) -> Dual {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    /// Cross product.
    pub fn cross(self, o: Self) -> Self {
        Self::new(
            self.y * o.z - self.z * o.y,
            self.z * o.x - self.x * o.z,
            self.x * o.y - self.y * o.x,
        )
    }
    /// Squared Euclidean length.
    pub fn norm_squared(self) -> Dual {
        self.dot(self)
    }
    /// Euclidean length (gradient 0 at the zero vector).
    pub fn norm(self) -> Dual {
        self.norm_squared().sqrt()
    }
    /// Unit vector in the same direction; `None` for the zero vector.
    pub fn normalize(self) -> Option<Self> {
        let n = self.norm();
        if n.v > 0.0 && n.v.is_finite() {
            Some(self / n)
        } else {
            None
        }
    }
    /// Component-wise map.
    fn map(self, f: impl Fn(Dual) -> Dual) -> Self {
        Self::new(f(self.x), f(self.y), f(self.z))
    }
}

impl Add for DVec3 {
    type Output = DVec3;
    fn add(self, o: DVec3) -> DVec3 {
        DVec3::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}
impl Sub for DVec3 {
    type Output = DVec3;
    fn sub(self, o: DVec3) -> DVec3 {
        DVec3::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}
impl Neg for DVec3 {
    type Output = DVec3;
    fn neg(self) -> DVec3 {
        self.map(|c| -c)
    }
}
impl Mul<Dual> for DVec3 {
    type Output = DVec3;
    fn mul(self, s: Dual) -> DVec3 {
        self.map(|c| c * s)
    }
}
impl Mul<f64> for DVec3 {
    type Output = DVec3;
    fn mul(self, s: f64) -> DVec3 {
        self.map(|c| c * s)
    }
}
impl Div<Dual> for DVec3 {
    type Output = DVec3;
    fn div(self, s: Dual) -> DVec3 {
        self.map(|c| c / s)
    }
}

/// A script number: plain (`FLOAT` or `INT`) or dual.
#[derive(Clone, Copy)]
pub(crate) enum Num {
    Plain(f64),
    Dual(Dual),
}

impl Num {
    pub(crate) fn from_dynamic(x: &Dynamic) -> Option<Self> {
        if let Some(d) = x.read_lock::<Dual>() {
            return Some(Num::Dual(*d));
        }
        if let Ok(f) = x.as_float() {
            return Some(Num::Plain(f));
        }
        x.as_int().ok().map(|i| Num::Plain(i as f64))
    }
    pub(crate) fn dual(self) -> Dual {
        match self {
            Num::Plain(f) => Dual::constant(f),
            Num::Dual(d) => d,
        }
    }
}

/// Reads argument `what` of `func` as a number or dual, or says why not.
pub(crate) fn num_arg(
    ctx: &NativeCallContext,
    func: &str,
    what: &str,
    x: &Dynamic,
) -> Result<Num, Box<EvalAltResult>> {
    Num::from_dynamic(x).ok_or_else(|| {
        host_error(
            ctx,
            format!(
                "{func}: `{what}` must be a number or a Dual, found {}",
                ctx.engine().map_type_name(x.type_name())
            ),
        )
    })
}

/// Applies a two-argument function to numbers or duals: a plain result when both
/// are plain, a dual otherwise.
fn lift2(
    ctx: &NativeCallContext,
    func: &str,
    a: &Dynamic,
    b: &Dynamic,
    fd: fn(Dual, Dual) -> Dual,
) -> Result<Dynamic, Box<EvalAltResult>> {
    let (a, b) = (
        num_arg(ctx, func, "first argument", a)?,
        num_arg(ctx, func, "second argument", b)?,
    );
    Ok(match (a, b) {
        (Num::Plain(x), Num::Plain(y)) => Dynamic::from_float(fd(x.into(), y.into()).v),
        _ => Dynamic::from(fd(a.dual(), b.dual())),
    })
}

/// Registers `$name` for (Dual, Dual) and Dual mixed with FLOAT or INT on either side.
macro_rules! register_mixed {
    ($b:ident, $name:expr, $f:expr, $ret:ty) => {{
        let f: fn(Dual, Dual) -> $ret = $f;
        $b.with_fn($name, move |a: Dual, c: Dual| f(a, c));
        $b.with_fn($name, move |a: Dual, c: FLOAT| f(a, Dual::constant(c)));
        $b.with_fn($name, move |a: FLOAT, c: Dual| f(Dual::constant(a), c));
        $b.with_fn($name, move |a: Dual, c: INT| {
            f(a, Dual::constant(c as FLOAT))
        });
        $b.with_fn($name, move |a: INT, c: Dual| {
            f(Dual::constant(a as FLOAT), c)
        });
    }};
}

impl CustomType for Dual {
    fn build(mut b: TypeBuilder<Self>) {
        b.with_name("Dual");
        register_mixed!(b, "+", |a, c| a + c, Dual);
        register_mixed!(b, "-", |a, c| a - c, Dual);
        register_mixed!(b, "*", |a, c| a * c, Dual);
        register_mixed!(b, "/", |a, c| a / c, Dual);
        register_mixed!(b, "**", |a, c| a.pow(c), Dual);
        register_mixed!(b, "pow", |a, c| a.pow(c), Dual);
        register_mixed!(b, "atan2", |a, c| a.atan2(c), Dual);
        register_mixed!(b, "min", |a, c| a.min(c), Dual);
        register_mixed!(b, "max", |a, c| a.max(c), Dual);
        // Comparisons are on values: a loss branches on where θ is, not on slopes.
        register_mixed!(b, "<", |a, c| a.v < c.v, bool);
        register_mixed!(b, "<=", |a, c| a.v <= c.v, bool);
        register_mixed!(b, ">", |a, c| a.v > c.v, bool);
        register_mixed!(b, ">=", |a, c| a.v >= c.v, bool);
        register_mixed!(b, "==", |a, c| a.v == c.v, bool);
        register_mixed!(b, "!=", |a, c| a.v != c.v, bool);
        b.with_fn("-", |a: Dual| -a);
        b.with_fn("+", |a: Dual| a);

        b.with_fn("sqrt", Dual::sqrt);
        b.with_fn("abs", Dual::abs);
        b.with_fn("sin", Dual::sin);
        b.with_fn("cos", Dual::cos);
        b.with_fn("tan", Dual::tan);
        b.with_fn("asin", Dual::asin);
        b.with_fn("acos", Dual::acos);
        b.with_fn("atan", Dual::atan);
        b.with_fn("tanh", Dual::tanh);
        b.with_fn("exp", Dual::exp);
        b.with_fn("ln", Dual::ln);
        b.with_fn("square", Dual::square);
        b.with_fn("relu", Dual::relu);
        b.with_fn("hinge", Dual::relu);
        b.with_fn("softplus", Dual::softplus);
        b.with_fn("smooth_abs", |x: Dual, eps: FLOAT| x.smooth_abs(eps));
        b.with_fn("smooth_abs", |x: Dual, eps: INT| x.smooth_abs(eps as FLOAT));

        b.with_fn("dual", Dual::constant);
        b.with_fn("dual", |x: INT| Dual::constant(x as FLOAT));
        b.with_fn("value", |x: Dual| x.v);
        b.with_fn("grad", |x: Dual| -> Array {
            x.grad().iter().map(|&g| Dynamic::from_float(g)).collect()
        });
        b.with_get("value", |x: &mut Dual| x.v);
        b.with_fn(
            "grad",
            |ctx: NativeCallContext, x: Dual, i: INT| -> Result<FLOAT, Box<EvalAltResult>> {
                if i < 0 {
                    return Err(host_error(&ctx, format!("grad: index {i} is negative")));
                }
                // A dual does not depend on seeds beyond its slots: derivative 0.
                Ok(usize::try_from(i)
                    .ok()
                    .and_then(|i| x.grad().get(i).copied())
                    .unwrap_or(0.0))
            },
        );
        b.with_fn("to_string", |x: &mut Dual| format!("{}", DisplayDual(x)));
        b.with_fn("to_debug", |x: &mut Dual| format!("{}", DisplayDual(x)));
    }
}

struct DisplayDual<'a>(&'a Dual);

impl std::fmt::Display for DisplayDual<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Dual({}; ∇ {:?})", self.0.v, self.0.grad())
    }
}

/// Reads a vector argument: a `DVec3` or an array of three numbers/duals.
pub(crate) fn vec_arg(
    ctx: &NativeCallContext,
    func: &str,
    what: &str,
    x: &Dynamic,
) -> Result<DVec3, Box<EvalAltResult>> {
    if let Some(v) = x.read_lock::<DVec3>() {
        return Ok(*v);
    }
    if let Some(a) = x.read_lock::<Array>() {
        if a.len() == 3 {
            let c = |i: usize| num_arg(ctx, func, what, &a[i]).map(Num::dual);
            return Ok(DVec3::new(c(0)?, c(1)?, c(2)?));
        }
        return Err(host_error(
            ctx,
            format!(
                "{func}: `{what}` must have 3 components, found an array of {}",
                a.len()
            ),
        ));
    }
    Err(host_error(
        ctx,
        format!(
            "{func}: `{what}` must be a vec3 or an array of 3 numbers, found {}",
            ctx.engine().map_type_name(x.type_name())
        ),
    ))
}

impl CustomType for DVec3 {
    fn build(mut b: TypeBuilder<Self>) {
        b.with_name("DVec3");
        b.with_get_set("x", |v: &mut DVec3| v.x, |v: &mut DVec3, c: Dual| v.x = c);
        b.with_get_set("y", |v: &mut DVec3| v.y, |v: &mut DVec3, c: Dual| v.y = c);
        b.with_get_set("z", |v: &mut DVec3| v.z, |v: &mut DVec3, c: Dual| v.z = c);
        for (axis, set) in [
            (
                "set$x",
                (|v: &mut DVec3, c| v.x = c) as fn(&mut DVec3, Dual),
            ),
            ("set$y", |v: &mut DVec3, c| v.y = c),
            ("set$z", |v: &mut DVec3, c| v.z = c),
        ] {
            b.with_fn(axis, move |v: &mut DVec3, c: FLOAT| {
                set(v, Dual::constant(c))
            });
            b.with_fn(axis, move |v: &mut DVec3, c: INT| {
                set(v, Dual::constant(c as FLOAT))
            });
        }
        b.with_fn(
            "vec3",
            |ctx: NativeCallContext, x: Dynamic, y: Dynamic, z: Dynamic| {
                let c = |w: &str, a: &Dynamic| num_arg(&ctx, "vec3", w, a).map(Num::dual);
                Ok::<_, Box<EvalAltResult>>(DVec3::new(c("x", &x)?, c("y", &y)?, c("z", &z)?))
            },
        );
        // The common all-dual case without the Dynamic fallback lookup.
        b.with_fn("vec3", DVec3::new);
        b.with_fn("vec3", |ctx: NativeCallContext, a: Array| {
            vec_arg(&ctx, "vec3", "argument", &Dynamic::from_array(a))
        });

        b.with_fn("+", |a: DVec3, c: DVec3| a + c);
        b.with_fn("-", |a: DVec3, c: DVec3| a - c);
        b.with_fn("-", |a: DVec3| -a);
        b.with_fn("*", |a: DVec3, s: Dual| a * s);
        b.with_fn("*", |s: Dual, a: DVec3| a * s);
        b.with_fn("*", |a: DVec3, s: FLOAT| a * s);
        b.with_fn("*", |s: FLOAT, a: DVec3| a * s);
        b.with_fn("*", |a: DVec3, s: INT| a * (s as FLOAT));
        b.with_fn("*", |s: INT, a: DVec3| a * (s as FLOAT));
        b.with_fn("/", |a: DVec3, s: Dual| a / s);
        b.with_fn("/", |a: DVec3, s: FLOAT| a * (1.0 / s));
        b.with_fn("/", |a: DVec3, s: INT| a * (1.0 / s as FLOAT));

        b.with_fn("dot", |a: DVec3, c: DVec3| a.dot(c));
        b.with_fn("cross", |a: DVec3, c: DVec3| a.cross(c));
        // Object poses reach scripts as arrays of numbers: let them mix with vec3s.
        type R<T> = Result<T, Box<EvalAltResult>>;
        for (name, f) in [
            ("+", (|a, c| a + c) as fn(DVec3, DVec3) -> DVec3),
            ("-", |a, c| a - c),
            ("cross", DVec3::cross),
        ] {
            b.with_fn(
                name,
                move |ctx: NativeCallContext, a: DVec3, c: Array| -> R<DVec3> {
                    Ok(f(
                        a,
                        vec_arg(&ctx, name, "second argument", &Dynamic::from_array(c))?,
                    ))
                },
            );
            b.with_fn(
                name,
                move |ctx: NativeCallContext, a: Array, c: DVec3| -> R<DVec3> {
                    Ok(f(
                        vec_arg(&ctx, name, "first argument", &Dynamic::from_array(a))?,
                        c,
                    ))
                },
            );
        }
        b.with_fn(
            "dot",
            |ctx: NativeCallContext, a: DVec3, c: Array| -> R<Dual> {
                Ok(a.dot(vec_arg(
                    &ctx,
                    "dot",
                    "second argument",
                    &Dynamic::from_array(c),
                )?))
            },
        );
        b.with_fn(
            "dot",
            |ctx: NativeCallContext, a: Array, c: DVec3| -> R<Dual> {
                Ok(vec_arg(&ctx, "dot", "first argument", &Dynamic::from_array(a))?.dot(c))
            },
        );
        b.with_fn("norm", |a: DVec3| a.norm());
        b.with_fn("norm_squared", |a: DVec3| a.norm_squared());
        b.with_fn("normalize", |ctx: NativeCallContext, a: DVec3| {
            a.normalize()
                .ok_or_else(|| host_error(&ctx, "normalize: the vector has zero length"))
        });
        b.with_fn("value", |a: DVec3| -> Array {
            a.values().iter().map(|&c| Dynamic::from_float(c)).collect()
        });
        b.with_fn("to_string", |a: &mut DVec3| {
            format!("vec3({}, {}, {})", a.x.v, a.y.v, a.z.v)
        });
        b.with_fn("to_debug", |a: &mut DVec3| {
            format!(
                "vec3({}, {}, {})",
                DisplayDual(&a.x),
                DisplayDual(&a.y),
                DisplayDual(&a.z)
            )
        });
    }
}

/// Registers [`Dual`], [`DVec3`], and the numeric functions scripts need on plain
/// numbers too (rhai's standard library lacks them, or has them for `FLOAT` only
/// while integer literals are `INT`).
pub fn register_dual_api(engine: &mut Engine) {
    engine.build_type::<Dual>().build_type::<DVec3>();

    let f = |x: INT| x as FLOAT;
    // rhai has these for FLOAT only; `sqrt(4)` would be "function not found".
    engine.register_fn("sqrt", move |x: INT| f(x).sqrt());
    engine.register_fn("sin", move |x: INT| f(x).sin());
    engine.register_fn("cos", move |x: INT| f(x).cos());
    engine.register_fn("tan", move |x: INT| f(x).tan());
    engine.register_fn("exp", move |x: INT| f(x).exp());
    engine.register_fn("ln", move |x: INT| f(x).ln());
    engine.register_fn("asin", move |x: INT| f(x).asin());
    engine.register_fn("acos", move |x: INT| f(x).acos());
    engine.register_fn("atan", move |x: INT| f(x).atan());
    engine.register_fn("tanh", move |x: INT| f(x).tanh());
    for (name, func) in [
        ("square", (|x| x * x) as fn(FLOAT) -> FLOAT),
        ("relu", |x: FLOAT| x.max(0.0)),
        ("hinge", |x: FLOAT| x.max(0.0)),
        ("softplus", |x: FLOAT| Dual::constant(x).softplus().v),
    ] {
        engine.register_fn(name, func);
        engine.register_fn(name, move |x: INT| func(x as FLOAT));
    }
    engine.register_fn("value", |x: FLOAT| x);
    engine.register_fn("value", |x: INT| x as FLOAT);
    engine.register_fn("grad", |_x: FLOAT, _i: INT| 0.0 as FLOAT);
    engine.register_fn("grad", |_x: INT, _i: INT| 0.0 as FLOAT);

    // Two/three-argument helpers on any mix of numbers (duals are handled by the
    // typed overloads in `Dual::build`; these catch the plain combinations).
    engine.register_fn("atan2", |ctx: NativeCallContext, y: Dynamic, x: Dynamic| {
        lift2(&ctx, "atan2", &y, &x, Dual::atan2)
    });
    engine.register_fn("pow", |ctx: NativeCallContext, a: Dynamic, p: Dynamic| {
        lift2(&ctx, "pow", &a, &p, Dual::pow)
    });
    engine.register_fn(
        "smooth_abs",
        |ctx: NativeCallContext, x: Dynamic, eps: Dynamic| {
            let eps = match num_arg(&ctx, "smooth_abs", "eps", &eps)? {
                Num::Plain(e) => e,
                Num::Dual(_) => {
                    return Err(host_error(&ctx, "smooth_abs: `eps` must be a plain number"));
                }
            };
            Ok::<_, Box<EvalAltResult>>(match num_arg(&ctx, "smooth_abs", "x", &x)? {
                Num::Plain(v) => Dynamic::from_float(Dual::constant(v).smooth_abs(eps).v),
                Num::Dual(d) => Dynamic::from(d.smooth_abs(eps)),
            })
        },
    );
    engine.register_fn(
        "clamp",
        |ctx: NativeCallContext, x: Dynamic, lo: Dynamic, hi: Dynamic| {
            let x = num_arg(&ctx, "clamp", "x", &x)?;
            let lo = num_arg(&ctx, "clamp", "lo", &lo)?;
            let hi = num_arg(&ctx, "clamp", "hi", &hi)?;
            if lo.dual().v > hi.dual().v {
                return Err(host_error(
                    &ctx,
                    format!(
                        "clamp: lower bound {} is above upper bound {}",
                        lo.dual().v,
                        hi.dual().v
                    ),
                ));
            }
            Ok::<_, Box<EvalAltResult>>(match (x, lo, hi) {
                (Num::Plain(x), Num::Plain(lo), Num::Plain(hi)) => {
                    Dynamic::from_float(x.clamp(lo, hi))
                }
                _ => Dynamic::from(x.dual().clamp(lo.dual(), hi.dual())),
            })
        },
    );
}
