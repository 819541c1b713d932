//! Units of the language: lengths, angles and durations, and their conversion to SI.

use std::fmt;

/// A physical dimension a quantity can have.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Dimension {
    /// Metres.
    Length,
    /// Radians.
    Angle,
    /// Seconds.
    Duration,
}

impl Dimension {
    /// The SI unit symbol.
    pub fn si_symbol(self) -> &'static str {
        match self {
            Dimension::Length => "m",
            Dimension::Angle => "rad",
            Dimension::Duration => "s",
        }
    }

    /// How to write a value of this dimension, for help lines.
    pub fn spelling_hint(self) -> &'static str {
        match self {
            Dimension::Length => "m, cm or mm",
            Dimension::Angle => "deg or rad",
            Dimension::Duration => "s or ms",
        }
    }

    /// The noun used in messages.
    pub fn noun(self) -> &'static str {
        match self {
            Dimension::Length => "length",
            Dimension::Angle => "angle",
            Dimension::Duration => "duration",
        }
    }
}

/// A unit written after a number.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Unit {
    /// Metre.
    M,
    /// Centimetre.
    Cm,
    /// Millimetre.
    Mm,
    /// Degree.
    Deg,
    /// Radian.
    Rad,
    /// Second.
    S,
    /// Millisecond.
    Ms,
}

impl Unit {
    /// Every unit.
    pub const ALL: [Unit; 7] = [
        Unit::M,
        Unit::Cm,
        Unit::Mm,
        Unit::Deg,
        Unit::Rad,
        Unit::S,
        Unit::Ms,
    ];

    /// Parse a unit symbol as written (`cm`, `deg`…).
    pub fn from_symbol(s: &str) -> Option<Unit> {
        Unit::ALL.into_iter().find(|u| u.symbol() == s)
    }

    /// The symbol.
    pub fn symbol(self) -> &'static str {
        match self {
            Unit::M => "m",
            Unit::Cm => "cm",
            Unit::Mm => "mm",
            Unit::Deg => "deg",
            Unit::Rad => "rad",
            Unit::S => "s",
            Unit::Ms => "ms",
        }
    }

    /// The dimension it measures.
    pub fn dimension(self) -> Dimension {
        match self {
            Unit::M | Unit::Cm | Unit::Mm => Dimension::Length,
            Unit::Deg | Unit::Rad => Dimension::Angle,
            Unit::S | Unit::Ms => Dimension::Duration,
        }
    }

    /// Convert a value in this unit to SI. Division keeps `6 cm` exactly equal to the literal `0.06`.
    pub fn to_si(self, value: f64) -> f64 {
        match self {
            Unit::M | Unit::Rad | Unit::S => value,
            Unit::Cm => value / 100.0,
            Unit::Mm | Unit::Ms => value / 1000.0,
            Unit::Deg => value.to_radians(),
        }
    }

    /// Convert an SI value to this unit.
    pub fn from_si(self, value: f64) -> f64 {
        match self {
            Unit::M | Unit::Rad | Unit::S => value,
            Unit::Cm => value * 100.0,
            Unit::Mm | Unit::Ms => value * 1000.0,
            Unit::Deg => value.to_degrees(),
        }
    }
}

impl fmt::Display for Unit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.symbol())
    }
}

/// Whether `text` is a plain decimal number (`6`, `-1.5`, `+0.25`): no exponent, so a
/// quantity written as text (`"6 cm"`) cannot be mistaken for one (`"1e"` is not `1 e`).
pub fn is_plain_decimal(text: &str) -> bool {
    !text.is_empty()
        && text
            .chars()
            .all(|c| c.is_ascii_digit() || matches!(c, '.' | '-' | '+'))
}

/// Format a number with at most 9 decimals and no trailing zeros (`0.06`, `6`, `-1.5`).
pub fn format_number(value: f64) -> String {
    if value == 0.0 {
        return "0".to_string();
    }
    let mut s = format!("{value:.9}");
    if s.contains('.') {
        while s.ends_with('0') {
            s.pop();
        }
        if s.ends_with('.') {
            s.pop();
        }
    }
    if s == "-0" { "0".to_string() } else { s }
}

/// Write an SI value of `dimension` in the unit a person would choose:
/// lengths in cm (mm below 1 cm when exact, m from 1 m), angles in degrees, durations in s.
pub fn format_si(value: f64, dimension: Dimension) -> String {
    let unit = match dimension {
        Dimension::Length => {
            let a = value.abs();
            if a >= 1.0 {
                Unit::M
            } else if a != 0.0 && a < 0.01 {
                Unit::Mm
            } else {
                Unit::Cm
            }
        }
        Dimension::Angle => Unit::Deg,
        Dimension::Duration => {
            if value.abs() < 1.0 && value != 0.0 {
                Unit::Ms
            } else {
                Unit::S
            }
        }
    };
    format!("{} {}", format_number(unit.from_si(value)), unit.symbol())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_match_literals() {
        assert_eq!(Unit::Cm.to_si(6.0), 0.06);
        assert_eq!(Unit::Mm.to_si(5.0), 0.005);
        assert_eq!(Unit::Deg.to_si(180.0), std::f64::consts::PI);
        assert_eq!(Unit::from_symbol("cm"), Some(Unit::Cm));
        assert_eq!(Unit::from_symbol("inch"), None);
    }

    #[test]
    fn si_formatting_round_trips() {
        assert_eq!(format_si(0.06, Dimension::Length), "6 cm");
        assert_eq!(format_si(-0.01, Dimension::Length), "-1 cm");
        assert_eq!(format_si(0.005, Dimension::Length), "5 mm");
        assert_eq!(format_si(1.2, Dimension::Length), "1.2 m");
        assert_eq!(format_si(0.0, Dimension::Length), "0 cm");
        assert_eq!(
            format_si(std::f64::consts::FRAC_PI_2, Dimension::Angle),
            "90 deg"
        );
        assert_eq!(format_si(0.5, Dimension::Duration), "500 ms");
        for v in [0.06, 0.123, 0.0025, 0.3, 1.5, -0.2] {
            let s = format_si(v, Dimension::Length);
            let (n, u) = s.split_once(' ').unwrap();
            let back = Unit::from_symbol(u).unwrap().to_si(n.parse().unwrap());
            assert!((back - v).abs() < 1e-12, "{v} -> {s} -> {back}");
        }
    }
}
