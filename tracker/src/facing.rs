//! Whether a point of the marker's surface faces a lens: the cosine the edge polish, the band
//! reading and the stereo fit all weigh points by.

use ctwin_geometry::Pose;

/// Cosine between the outward normal at a marker point (in `{wm}`) and the direction from the
/// point to the lens.
pub fn facing_cosine(lens_t_wm: &Pose, wm_p: nalgebra::Point3<f64>) -> f64 {
    let p = lens_t_wm.transform_point(&wm_p);
    let n = lens_t_wm.transform_vector(&nalgebra::Vector3::new(wm_p.x, wm_p.y, 0.0).normalize());
    -n.dot(&p.coords.normalize())
}
