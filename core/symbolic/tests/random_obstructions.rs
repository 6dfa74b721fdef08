//! Seeded random obstruction graphs on the tabletop domain: a plan exists exactly when
//! the graph is acyclic, every plan found is valid, and every cycle is reported as
//! unsolvable (which only the real search can prove: the relaxation ignores the
//! negative preconditions that encode obstructions).

mod common;

use common::{assert_valid, grasp_order};
use metatamp_symbolic::fixtures::{tabletop_domain, tabletop_problem};
use metatamp_symbolic::{GeneratorConfig, GeneratorStatus, GroundAtom, PlanGenerator};

/// xorshift64*: enough randomness for test cases, and no dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

fn acyclic(n: usize, edges: &[(usize, usize)]) -> bool {
    // Kahn's algorithm.
    let mut indeg = vec![0; n];
    for &(_, o) in edges {
        indeg[o] += 1;
    }
    let mut ready: Vec<usize> = (0..n).filter(|&i| indeg[i] == 0).collect();
    let mut done = 0;
    while let Some(b) = ready.pop() {
        done += 1;
        for &(x, o) in edges {
            if x == b {
                indeg[o] -= 1;
                if indeg[o] == 0 {
                    ready.push(o);
                }
            }
        }
    }
    done == n
}

#[test]
fn plans_exist_exactly_for_acyclic_obstructions() {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let (mut solvable, mut unsolvable) = (0, 0);
    for case in 0..60 {
        let n = 3 + rng.below(5) as usize;
        let mut edges = Vec::new();
        for _ in 0..rng.below(2 * n as u64) {
            let (b, o) = (rng.below(n as u64) as usize, rng.below(n as u64) as usize);
            if b != o && !edges.contains(&(b, o)) {
                edges.push((b, o));
            }
        }
        let mut problem = tabletop_problem(n);
        for &(b, o) in &edges {
            problem.init.push(GroundAtom::new(
                "obstructs",
                [format!("o{}", b + 1), format!("o{}", o + 1)],
            ));
        }
        let mut g =
            PlanGenerator::new(tabletop_domain(), problem, GeneratorConfig::default()).unwrap();
        match g.next_plan() {
            Some(plan) => {
                assert!(
                    acyclic(n, &edges),
                    "case {case}: plan for cyclic {edges:?}: {plan}"
                );
                assert_valid(g.domain(), g.problem(), &plan);
                assert_eq!(plan.len(), 4 * n, "case {case}");
                let order = grasp_order(&plan);
                for &(b, o) in &edges {
                    let pos = |i: usize| {
                        order
                            .iter()
                            .position(|x| *x == format!("o{}", i + 1))
                            .unwrap()
                    };
                    assert!(
                        pos(b) < pos(o),
                        "case {case}: o{} before o{}: {plan}",
                        b + 1,
                        o + 1
                    );
                }
                solvable += 1;
            }
            None => {
                assert!(
                    !acyclic(n, &edges),
                    "case {case}: no plan for acyclic {edges:?}"
                );
                assert_eq!(
                    *g.status(),
                    GeneratorStatus::Unsolvable {
                        unachievable_goal: None
                    }
                );
                unsolvable += 1;
            }
        }
    }
    // The seed must exercise both outcomes, or the test proves little.
    assert!(
        solvable >= 10 && unsolvable >= 10,
        "{solvable} solvable, {unsolvable} unsolvable"
    );
}
