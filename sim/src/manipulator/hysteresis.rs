//! Backlash (the play operator): the simplest hysteresis a cable or gear train shows.
//!
//! The output follows the input only once the input has moved more than half the play
//! `width` away from it; inside the band the output stays where it is. So up-going and
//! down-going commands to the same value end at outputs `width` apart, and the state (the
//! current output) is the memory that a simulator step must carry.

use serde::{Deserialize, Serialize};

/// One backlash channel.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Backlash {
    width: f64,
    output: Option<f64>,
}

impl Backlash {
    /// A channel with total play `width` (in the unit of its input); the first input sets the
    /// output (centred in the band).
    pub fn new(width: f64) -> Self {
        Self {
            width: width.max(0.0),
            output: None,
        }
    }

    /// Feed the next input; returns the output.
    pub fn update(&mut self, input: f64) -> f64 {
        let half = 0.5 * self.width;
        let out = match self.output {
            None => input,
            Some(y) if input - y > half => input - half,
            Some(y) if y - input > half => input + half,
            Some(y) => y,
        };
        self.output = Some(out);
        out
    }

    /// The current output, if any input was given.
    pub fn output(&self) -> Option<f64> {
        self.output
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn play_operator_loops() {
        let mut b = Backlash::new(0.2);
        assert_eq!(b.update(0.0), 0.0);
        assert_eq!(b.update(0.05), 0.0); // inside the band
        assert!((b.update(0.5) - 0.4).abs() < 1e-15); // dragged up
        assert!((b.update(0.45) - 0.4).abs() < 1e-15); // reversal: stays
        assert!((b.update(0.0) - 0.1).abs() < 1e-15); // dragged down
        // Up to 0.3 and down to 0.3 end 0.2 apart.
        let (mut up, mut down) = (Backlash::new(0.2), Backlash::new(0.2));
        up.update(0.0);
        down.update(0.6);
        let (a, c) = (up.update(0.3), down.update(0.3));
        assert!((c - a - 0.2).abs() < 1e-15);
    }
}
