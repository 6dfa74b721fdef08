use metatamp_symbolic::*;
fn main() {
    let (d, p) = fixtures::sussman();
    let t = ground(&d, &p).unwrap();
    let mut h = FfHeuristic::new(&t);
    let mut e = PlanEnumerator::new(&t, EnumerationConfig { prune_dominated: false, ..Default::default() });
    let mut st = SearchStats::default();
    for _ in 0..4 {
        let r = e.next_plan(&t, &mut h, &mut st);
        println!("{:?} nodes {} {:?}", r.map(|p| p.iter().map(|&a| t.action_name(a)).collect::<Vec<_>>()), e.nodes(), st);
    }
}
