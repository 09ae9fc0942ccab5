//! Parsers for the comma-separated number lists of the command line.

/// Parse exactly `N` comma-separated finite numbers (`"1, -2.5,3"`).
pub fn parse_numbers<const N: usize>(text: &str) -> Result<[f64; N], String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != N {
        return Err(format!(
            "expected {N} comma-separated numbers, got {}",
            parts.len()
        ));
    }
    let mut out = [0.0; N];
    for (slot, part) in out.iter_mut().zip(&parts) {
        let value: f64 = part
            .parse()
            .map_err(|_| format!("'{part}' is not a number"))?;
        if !value.is_finite() {
            return Err(format!("'{part}' is not a finite number"));
        }
        *slot = value;
    }
    Ok(out)
}

/// clap value parser for six numbers.
pub fn six(text: &str) -> Result<[f64; 6], String> {
    parse_numbers::<6>(text)
}

/// clap value parser for three numbers.
pub fn three(text: &str) -> Result<[f64; 3], String> {
    parse_numbers::<3>(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_refuses() {
        assert_eq!(three("1, -2.5,3e1"), Ok([1.0, -2.5, 30.0]));
        assert!(three("1,2").unwrap_err().contains("expected 3"));
        assert!(three("1,2,x").unwrap_err().contains("'x' is not a number"));
        assert!(three("1,2,NaN").unwrap_err().contains("finite"));
        assert!(three("1,2,inf").unwrap_err().contains("finite"));
        assert!(three("1,,3").is_err());
    }
}
