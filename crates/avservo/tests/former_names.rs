//! The former public names still resolve (deprecated aliases, kept for one release).
#![allow(deprecated)]

use avservo::config::Config;
use nalgebra::Vector2;

#[test]
fn former_names_still_resolve() {
    let cfg = Config::default_preset();
    assert_eq!(avservo::camera::camera_matrix(&cfg.camera), avservo::projection::camera_matrix(&cfg.camera));
    let _: avservo::controller::CtrlState = avservo::paper_law::CtrlState::zeros();
    let _: fn(&Config) -> _ = avservo::sampled::supervised_paper;
    let _: fn(&Config) -> _ = avservo::any_controller::supervised;
    let arm = avservo::arm::Arm::new(&cfg.arm);
    let trig = avservo::arm::Trig::new(&Vector2::new(0.3, 1.1));
    assert_eq!(arm.forward_kinematics_t(&trig), arm.forward_kinematics_trig(&trig));
    let out = avservo::plant::arm_open_loop(&cfg, &[0.0, 0.1], &[Vector2::zeros()], &[0.05]).unwrap();
    assert_eq!(out, avservo::open_loop::arm_open_loop(&cfg, &[0.0, 0.1], &[Vector2::zeros()], &[0.05]).unwrap());
}
