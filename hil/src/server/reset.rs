//! The twin-only reset over the transport (`twin/reset` → `twin/reset_done`), and the
//! robot-side tracker's marker pose that a served twin publishes with each state.

use super::{RobotProcess, RobotServer};
use crate::HilError;
use crate::convert;
use crate::msgs::{RosMessage, StringStamped};
use ctwin_geometry::Pose;

/// A marker pose as an optical tracking system reports one: `ll_T_wm` at the frame's stamp,
/// with the tracker's standard deviations of position (m) and orientation (rad).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackedMarker {
    /// `ll_T_wm`.
    pub ll_t_wm: Pose,
    /// Standard deviation of the position (m, each axis) and of the orientation (rad, each
    /// axis), as the tracker's fit implies.
    pub std: [f64; 2],
}

impl TrackedMarker {
    /// The row-major 6×6 covariance over (x, y, z, rx, ry, rz), diagonal: the tracker reports
    /// one deviation for position and one for orientation.
    pub fn covariance(&self) -> [f64; 36] {
        let mut c = [0.0; 36];
        for i in 0..6 {
            c[i * 7] = self.std[i / 3].powi(2);
        }
        c
    }
}

impl RobotServer {
    /// Answer a reset request on the reset-done topic; `true` when the robot went back to its
    /// start.
    pub(super) fn handle_reset(
        &mut self,
        robot: &mut dyn RobotProcess,
        payload: &[u8],
    ) -> Result<bool, HilError> {
        let request = match StringStamped::decode(payload) {
            Ok(r) => r,
            Err(e) => {
                self.drops.drop_payload("robot", "twin/reset", &e);
                return Ok(false);
            }
        };
        let (answer, done) = if self.config.free_running {
            (
                Err("a free-running robot follows the wall clock and cannot be reset".into()),
                false,
            )
        } else {
            match robot.reset(&request.string) {
                Ok(a) => (Ok(a), true),
                Err(e) => (Err(e), false),
            }
        };
        let string = match answer {
            Ok(a) => a,
            Err(e) => {
                eprintln!("robot: reset refused: {e}");
                serde_json::json!({ "error": e }).to_string()
            }
        };
        self.reset_done.send(&StringStamped {
            header: convert::header(robot.stamp(), ""),
            string,
        })?;
        Ok(done)
    }
}
