//! Prints where the bundled iiwa14 can reach a side grasp (horizontal, pointing
//! away from the base) and a top grasp (pointing down) collision-free, on a grid
//! over the table height: used to lay out the tabletop scene.
use metatamp_tamp::script_api::pose_from_theta;
use metatamp_world::SeededRng;
use metatamp_world::collision::CollisionChecker;
use metatamp_world::robot::IkOptions;
use metatamp_world::scene::Scene;
use rand::SeedableRng;

fn main() {
    let scene = Scene::tabletop(vec![]);
    let mut checker = CollisionChecker::new(&scene).expect("checker");
    checker.set_state(&scene.initial_state());
    let mut rng = SeededRng::seed_from_u64(0);
    for (label, z, pitch) in [("side z=0.12", 0.12, 0.0), ("top z=0.08", 0.08, std::f64::consts::FRAC_PI_2)] {
        println!("{label}: rows x from -0.3 to 0.7, cols y from -1.0 to 1.0 (# ok, . fail)");
        for xi in 0..21 {
            let x = -0.3 + xi as f64 * 0.05;
            let mut row = String::new();
            for yi in 0..41 {
                let y = -1.0 + yi as f64 * 0.05;
                let yaw = y.atan2(x);
                let th = [x, y, z, yaw, pitch];
                let ok = scene
                    .robot
                    .ik(&pose_from_theta(&th), &IkOptions::default(), Some(&scene.robot.home()), &mut rng)
                    .is_some_and(|q| checker.is_valid(&q));
                row.push(if ok { '#' } else { '.' });
            }
            println!("x={x:.2} {row}");
        }
    }
}
