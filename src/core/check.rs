//! Range checks of input numbers that name the offending field: one
//! [`Fields`] per source of input (a scenario file, a model file, learning
//! settings, the options of a run), each with its own error type, so that
//! every path (file, flag, Python) rejects a bad number with the same words.

use std::fmt::Display;

/// Largest magnitude accepted for any number of an input (lengths, times,
/// gains, angles): beyond it products in the rows and figures overflow.
pub const MAX_MAGNITUDE: f64 = 1e9;

/// Makes the error of a check from `(field, value as printed, what was expected)`.
type Invalid<'a, E> = Box<dyn Fn(&str, String, &str) -> E + 'a>;

/// Checks on numbers whose failures become `E` through one constructor.
pub struct Fields<'a, E> {
    invalid: Invalid<'a, E>,
}

impl<'a, E> Fields<'a, E> {
    /// Checks whose errors `invalid(field, value, expected)` makes.
    pub fn new(invalid: impl Fn(&str, String, &str) -> E + 'a) -> Self {
        Self {
            invalid: Box::new(invalid),
        }
    }

    /// The error for `field` = `value`.
    pub fn invalid(&self, field: &str, value: impl Display, expected: &str) -> E {
        (self.invalid)(field, value.to_string(), expected)
    }

    /// `Ok` when `holds`, else the error for `field` = `value`.
    pub fn require(
        &self,
        holds: bool,
        field: &str,
        value: impl Display,
        expected: &str,
    ) -> Result<(), E> {
        if holds {
            Ok(())
        } else {
            Err(self.invalid(field, value, expected))
        }
    }

    /// Finite and of magnitude at most [`MAX_MAGNITUDE`].
    pub fn finite(&self, field: &str, v: f64) -> Result<(), E> {
        self.require(
            v.is_finite() && v.abs() <= MAX_MAGNITUDE,
            field,
            format!("{v:?}"),
            "a finite number of magnitude at most 1e9",
        )
    }

    /// Finite and `> 0`.
    pub fn positive(&self, field: &str, v: f64) -> Result<(), E> {
        self.finite(field, v)?;
        self.require(v > 0.0, field, v, "a positive number")
    }

    /// Finite and `>= 0`.
    pub fn non_negative(&self, field: &str, v: f64) -> Result<(), E> {
        self.finite(field, v)?;
        self.require(v >= 0.0, field, v, "a number >= 0")
    }

    /// Finite and within `[low, high]` (`expected` says so in words).
    pub fn within(
        &self,
        field: &str,
        v: f64,
        [low, high]: [f64; 2],
        expected: &str,
    ) -> Result<(), E> {
        self.finite(field, v)?;
        self.require((low..=high).contains(&v), field, v, expected)
    }

    /// A share in `[0, 1]`.
    pub fn share(&self, field: &str, v: f64) -> Result<(), E> {
        self.within(field, v, [0.0, 1.0], "a number in [0, 1]")
    }

    /// A finite interval `[low, high]` with `low <= high`.
    pub fn interval(&self, field: &str, r: [f64; 2]) -> Result<(), E> {
        self.finite(&format!("{field}[0]"), r[0])?;
        self.finite(&format!("{field}[1]"), r[1])?;
        self.require(
            r[0] <= r[1],
            field,
            format!("{r:?}"),
            "an interval [low, high] with low <= high",
        )
    }

    /// A count of at least `min`.
    pub fn at_least(&self, field: &str, n: usize, min: usize) -> Result<(), E> {
        self.require(n >= min, field, n, &format!("at least {min}"))
    }

    /// A count of at most `max`.
    pub fn at_most(&self, field: &str, n: usize, max: usize) -> Result<(), E> {
        self.require(n <= max, field, n, &format!("at most {max}"))
    }

    /// `check` on each `(names[i], values[i])`.
    pub fn each(
        &self,
        names: &[&str],
        values: &[f64],
        check: fn(&Self, &str, f64) -> Result<(), E>,
    ) -> Result<(), E> {
        for (name, v) in names.iter().zip(values) {
            check(self, name, *v)?;
        }
        Ok(())
    }

    /// Every entry finite (`field[i]` names the first that is not).
    pub fn all_finite(&self, field: &str, v: &[f64]) -> Result<(), E> {
        for (i, x) in v.iter().enumerate() {
            self.finite(&format!("{field}[{i}]"), *x)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fields() -> Fields<'static, String> {
        Fields::new(|field, value, expected| format!("{field} = {value}: {expected}"))
    }

    #[test]
    fn each_check_names_the_field_and_the_value() {
        let f = fields();
        assert_eq!(
            f.positive("gains.p1", -1.0).unwrap_err(),
            "gains.p1 = -1: a positive number"
        );
        assert_eq!(
            f.finite("dt", f64::NAN).unwrap_err(),
            "dt = NaN: a finite number of magnitude at most 1e9"
        );
        assert_eq!(
            f.finite("x", 2e9).unwrap_err(),
            "x = 2000000000.0: a finite number of magnitude at most 1e9"
        );
        assert_eq!(
            f.interval("band", [2.0, 1.0]).unwrap_err(),
            "band = [2.0, 1.0]: an interval [low, high] with low <= high"
        );
        assert_eq!(
            f.interval("band", [0.0, f64::INFINITY]).unwrap_err(),
            "band[1] = inf: a finite number of magnitude at most 1e9"
        );
        assert_eq!(
            f.share("s", 1.5).unwrap_err(),
            "s = 1.5: a number in [0, 1]"
        );
        assert_eq!(f.at_least("n", 0, 1).unwrap_err(), "n = 0: at least 1");
        assert_eq!(
            f.all_finite("v", &[1.0, f64::NEG_INFINITY]).unwrap_err(),
            "v[1] = -inf: a finite number of magnitude at most 1e9"
        );
        assert!(f.positive("p", 1e-300).is_ok());
        assert!(f.non_negative("p", 0.0).is_ok());
        assert!(f.within("w", 0.5, [0.0, 1.0], "in [0, 1]").is_ok());
        assert!(f.each(&["a", "b"], &[1.0, 2.0], Fields::positive).is_ok());
        assert_eq!(
            f.each(&["a", "b"], &[1.0, 0.0], Fields::positive)
                .unwrap_err(),
            "b = 0: a positive number"
        );
    }
}
