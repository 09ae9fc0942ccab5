//! A stereo camera without a renderer: each marker ray-cast through the rig's lens models
//! where the caller puts it (black and white on grey, no lighting, no noise), honouring the
//! regions the cycle asks for as a region read-out does. The cycle's tests, the plug-in
//! examples and a lab's first steps with its own controller or tracker run on it with the
//! controller crate alone.

use super::{StereoFrame, StereoFrameSource, Timestamp};
use crate::error::DriverError;
use ctwin_assets::catalog::MarkerDesign;
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::grey::Rect;
use ctwin_tracker::synthetic::draw_markers_in;

/// What the next frame shows.
type Exposure = (Timestamp, u64, Vec<(Pose, MarkerDesign)>);

/// A ray-cast stereo camera.
pub struct RayCastCamera {
    rig: StereoRig,
    next: Option<Exposure>,
    requests: Vec<[Rect; 2]>,
}

impl RayCastCamera {
    /// A camera of `rig`, with nothing exposed yet.
    pub fn new(rig: StereoRig) -> Self {
        Self {
            rig,
            next: None,
            requests: Vec::new(),
        }
    }

    /// The next frame, taken at `stamp` as the source's `sequence`-th, shows each marker
    /// at its `ll_T_wm`. Without a call before a cycle, the cycle's frame does not come.
    pub fn expose(&mut self, stamp: Timestamp, sequence: u64, markers: Vec<(Pose, MarkerDesign)>) {
        self.next = Some((stamp, sequence, markers));
    }

    /// Every region pair asked for so far (left, right), oldest first.
    pub fn requests(&self) -> &[[Rect; 2]] {
        &self.requests
    }
}

impl StereoFrameSource for RayCastCamera {
    fn rig(&self) -> &StereoRig {
        &self.rig
    }

    fn request_regions(&mut self, regions: &[Rect; 2]) {
        self.requests.push(*regions);
    }

    fn next_stereo_frame(&mut self) -> Result<Option<StereoFrame>, DriverError> {
        let Some((stamp, sequence, markers)) = self.next.take() else {
            return Ok(None);
        };
        let whole = |w: u32, h: u32| Rect {
            x0: 0,
            y0: 0,
            x1: w as i32,
            y1: h as i32,
        };
        let [l, r] = self.requests.last().copied().unwrap_or([
            whole(self.rig.left.width, self.rig.left.height),
            whole(self.rig.right.width, self.rig.right.height),
        ]);
        let rl_t_ll = self.rig.ll_t_rl.inverse();
        let left: Vec<(Pose, &MarkerDesign)> = markers.iter().map(|(p, d)| (*p, d)).collect();
        let right: Vec<(Pose, &MarkerDesign)> =
            markers.iter().map(|(p, d)| (rl_t_ll * *p, d)).collect();
        StereoFrame::new(
            stamp,
            sequence,
            draw_markers_in(&self.rig.left, &left, &l, 3),
            draw_markers_in(&self.rig.right, &right, &r, 3),
        )
        .map(Some)
        .map_err(DriverError::from)
    }
}
