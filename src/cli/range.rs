//! Lists of values on the command line: `0.9`, `0.7,0.8,0.9`, `0.70:0.99:0.01`, or a mix.

/// Why a value list was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RangeError {
    #[error("'{0}' is not a number")]
    NotANumber(String),
    #[error("'{0}' is not a range: write start:stop:step, e.g. 0.70:0.99:0.01")]
    Malformed(String),
    #[error("in '{0}', the step must be positive and the stop not below the start")]
    Direction(String),
    #[error("'{0}' expands to more than {MAX_VALUES} values")]
    TooMany(String),
    #[error("the list is empty")]
    Empty,
}

const MAX_VALUES: usize = 100_000;

/// Parses a comma-separated list of numbers and inclusive ranges `start:stop:step`.
///
/// The stop is included when it lies on the grid within round-off; grid points are
/// rounded to 12 decimals so that `0.70:0.99:0.01` yields 0.71, not 0.7100000000000001.
///
/// ```
/// use usf::cli::range::parse_values;
/// assert_eq!(parse_values("0.7:0.9:0.1").unwrap(), vec![0.7, 0.8, 0.9]);
/// assert_eq!(parse_values("0.5,1").unwrap(), vec![0.5, 1.0]);
/// ```
pub fn parse_values(text: &str) -> Result<Vec<f64>, RangeError> {
    let mut out = Vec::new();
    for item in text.split(',').map(str::trim) {
        if item.is_empty() {
            continue;
        }
        let parts: Vec<&str> = item.split(':').collect();
        match parts.as_slice() {
            [one] => out.push(number(one)?),
            [start, stop, step] => {
                let (start, stop, step) = (number(start)?, number(stop)?, number(step)?);
                if step <= 0.0 || stop < start {
                    return Err(RangeError::Direction(item.to_string()));
                }
                let steps = ((stop - start) / step + 1e-9).floor();
                if steps >= MAX_VALUES as f64 {
                    return Err(RangeError::TooMany(item.to_string()));
                }
                for k in 0..=steps as usize {
                    let v = start + k as f64 * step;
                    out.push((v * 1e12).round() / 1e12);
                }
            }
            _ => return Err(RangeError::Malformed(item.to_string())),
        }
        if out.len() > MAX_VALUES {
            return Err(RangeError::TooMany(text.to_string()));
        }
    }
    if out.is_empty() {
        return Err(RangeError::Empty);
    }
    Ok(out)
}

fn number(s: &str) -> Result<f64, RangeError> {
    let s = s.trim();
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(RangeError::NotANumber(s.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_sweep_has_thirty_points() {
        let v = parse_values("0.70:0.99:0.01").unwrap();
        assert_eq!(v.len(), 30);
        assert_eq!(v[1], 0.71);
        assert_eq!(*v.last().unwrap(), 0.99);
    }

    #[test]
    fn mixed_lists() {
        assert_eq!(
            parse_values("0.5, 0.6:0.8:0.1,1").unwrap(),
            vec![0.5, 0.6, 0.7, 0.8, 1.0]
        );
    }

    #[test]
    fn malformed() {
        for bad in [
            "",
            "abc",
            "0.7:0.9",
            "0.7:0.9:0",
            "0.9:0.7:0.1",
            "nan",
            "0.1:1:1e-9",
            "1:2:3:4",
        ] {
            assert!(parse_values(bad).is_err(), "{bad} was accepted");
        }
    }
}
