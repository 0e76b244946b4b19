//! The coupled system of both FMUs driven the way the project's harness does (Gauss-Seidel, 0.1 s
//! communication step): the controller is the one linked in-process (`Api` from its own symbols),
//! the plant comes from its packaged binary (`dl`). Used by the memory and concurrency tests.
#![allow(dead_code)]

use std::sync::OnceLock;

use super::dl;
use super::*;

/// Value references of the plant, read from `modelDescription/two_link_arm.xml`.
#[derive(Debug, Clone, Copy)]
pub struct PlantVrs {
    pub u: [u32; 2],
    pub x: [u32; 4],
    pub clearance: u32,
    pub energy: u32,
}

/// The plant library (loaded once per process) and its value references.
pub fn plant() -> (Api, PlantVrs) {
    static PLANT: OnceLock<(Api, PlantVrs)> = OnceLock::new();
    *PLANT.get_or_init(|| {
        let root = dl::workspace_root(env!("CARGO_MANIFEST_DIR"));
        let xml = std::fs::read_to_string(root.join("modelDescription/two_link_arm.xml")).unwrap();
        let guid: &'static str = Box::leak(xml_attribute(&xml, None, "guid").into_boxed_str());
        let vr = |n: &str| {
            xml_attribute(&xml, Some(n), "valueReference")
                .parse::<u32>()
                .unwrap()
        };
        let vrs = PlantVrs {
            u: [vr("u1"), vr("u2")],
            x: [vr("theta1"), vr("omega1"), vr("theta2"), vr("omega2")],
            clearance: vr("clearance"),
            energy: vr("energy"),
        };
        let lib = dl::unpack_binary(&root, "two_link_arm");
        (dl::load(&lib, guid), vrs)
    })
}

/// What one coupled step produced (every output the two FMUs give, for bit-for-bit comparison).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    pub x: [f64; 4],
    pub u: [f64; 2],
    pub status: i32,
    pub iterations: i32,
    pub cost: f64,
    pub predicted_clearance: f64,
    pub plant_clearance: f64,
    pub energy: f64,
}

impl StepRecord {
    /// The record as bit patterns (NaN-safe, -0.0-exact comparison).
    pub fn bits(&self) -> Vec<u64> {
        let mut v: Vec<u64> = self.x.iter().chain(&self.u).map(|f| f.to_bits()).collect();
        v.extend(
            [
                self.cost,
                self.predicted_clearance,
                self.plant_clearance,
                self.energy,
            ]
            .map(f64::to_bits),
        );
        v.push(self.status as u64);
        v.push(self.iterations as u64);
        v
    }
}

/// Controller vrs, looked up by name in the variables of `arm_nmpc::fmu::variables::model_info()`
/// (passed in by the test binary that links the controller).
#[derive(Debug, Clone, Copy)]
pub struct ControllerVrs {
    pub x: [u32; 4],
    pub u: [u32; 2],
    pub status: u32,
    pub iterations: u32,
    pub cost: u32,
    pub predicted_clearance: u32,
    pub target: [u32; 2],
}

impl ControllerVrs {
    pub fn from_variables(vars: &[fmi2_cs::description::Variable]) -> ControllerVrs {
        let vr = |n: &str| {
            vars.iter()
                .find(|v| v.name == n)
                .unwrap_or_else(|| panic!("the controller has no variable {n}"))
                .vr
        };
        ControllerVrs {
            x: [vr("theta1"), vr("omega1"), vr("theta2"), vr("omega2")],
            u: [vr("u1"), vr("u2")],
            status: vr("status"),
            iterations: vr("iterations"),
            cost: vr("cost"),
            predicted_clearance: vr("predicted_clearance"),
            target: [vr("target_theta1"), vr("target_theta2")],
        }
    }
}

/// One controller + plant pair.
#[derive(Debug)]
pub struct Pair {
    pub controller: Fmu,
    pub plant: Fmu,
    pub cv: ControllerVrs,
    pub pv: PlantVrs,
    pub t: f64,
}

impl Pair {
    /// Both instantiated and initialised from `x0`; `setup` sets controller parameters.
    pub fn new(
        controller_api: Api,
        cv: ControllerVrs,
        name: &str,
        x0: [f64; 4],
        setup: impl Fn(&Fmu),
    ) -> Pair {
        let (plant_api, pv) = plant();
        let controller = Fmu::new(controller_api, &format!("{name}_nmpc"), false);
        let plant = Fmu::new(plant_api, &format!("{name}_arm"), false);
        controller
            .rec
            .drop_lines
            .store(true, std::sync::atomic::Ordering::Relaxed);
        plant
            .rec
            .drop_lines
            .store(true, std::sync::atomic::Ordering::Relaxed);
        setup(&controller);
        let start = [
            xml_vr("theta1_0"),
            xml_vr("omega1_0"),
            xml_vr("theta2_0"),
            xml_vr("omega2_0"),
        ];
        assert_eq!(plant.set_reals(&start, &x0), fmi2OK);
        assert_eq!(controller.set_reals(&cv.x, &x0), fmi2OK);
        plant.init(0.0);
        controller.init(0.0);
        assert_eq!(plant.exit_init(), fmi2OK, "{}", plant.log_text());
        assert!(
            controller.exit_init() <= fmi2Warning,
            "{}",
            controller.log_text()
        );
        Pair {
            controller,
            plant,
            cv,
            pv,
            t: 0.0,
        }
    }

    /// One Gauss-Seidel step: measurement -> controller step -> command -> plant step.
    pub fn step(&mut self) -> StepRecord {
        let mut x = [0.0; 4];
        assert_eq!(self.plant.get_reals(&self.pv.x, &mut x), fmi2OK);
        assert_eq!(self.controller.set_reals(&self.cv.x, &x), fmi2OK);
        let s = self.controller.do_step(self.t, 0.1);
        assert!(
            s <= fmi2Warning,
            "controller step at t = {}: {s}: {}",
            self.t,
            self.controller.log_text()
        );
        let mut u = [0.0; 2];
        assert_eq!(self.controller.get_reals(&self.cv.u, &mut u), fmi2OK);
        assert_eq!(self.plant.set_reals(&self.pv.u, &u), fmi2OK);
        let s = self.plant.do_step(self.t, 0.1);
        assert_eq!(
            s,
            fmi2OK,
            "plant step at t = {}: {}",
            self.t,
            self.plant.log_text()
        );
        self.t += 0.1;
        // Warnings are delivered regardless of the debug switches; keep the recorders empty.
        self.controller.take_lines();
        self.plant.take_lines();
        StepRecord {
            x,
            u,
            status: self.controller.get_integer(self.cv.status),
            iterations: self.controller.get_integer(self.cv.iterations),
            cost: self.controller.get_real(self.cv.cost),
            predicted_clearance: self.controller.get_real(self.cv.predicted_clearance),
            plant_clearance: self.plant.get_real(self.pv.clearance),
            energy: self.plant.get_real(self.pv.energy),
        }
    }

    pub fn set_target(&self, target: [f64; 2]) {
        assert_eq!(self.controller.set_reals(&self.cv.target, &target), fmi2OK);
    }
}

fn xml_vr(name: &str) -> u32 {
    static XML: OnceLock<String> = OnceLock::new();
    let xml = XML.get_or_init(|| {
        let root = dl::workspace_root(env!("CARGO_MANIFEST_DIR"));
        std::fs::read_to_string(root.join("modelDescription/two_link_arm.xml")).unwrap()
    });
    xml_attribute(xml, Some(name), "valueReference")
        .parse()
        .unwrap()
}
