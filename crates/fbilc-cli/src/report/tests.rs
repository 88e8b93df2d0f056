use super::*;

#[test]
fn pole_radii_near_the_unit_circle_keep_their_distance() {
    assert_eq!(fmt_radius(0.99999999588), "1 − 4.1e-9");
    assert_eq!(stability(0.99999999588), "marginal");
    assert_eq!(fmt_radius(1.00002), "1 + 2.0e-5");
    assert_eq!(fmt_radius(0.9887270652), "0.98872707");
    assert_eq!(stability(0.9887), "yes");
    assert_eq!(stability(9.66), "no");
    assert_eq!(fmt_opt(Some(1.2e-12)), "1.200e-12");
}
