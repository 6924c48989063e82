//! Implementations of the offline subcommands (`check`, `workspace`).

use shaketable_kinematics::config::TableConfig;
use shaketable_kinematics::workspace::{self, SweepOptions, AXES, PAPER_TABLE_1};
use std::path::Path;

fn unit(axis: usize, v: f64) -> f64 {
    if axis < 3 {
        v * 1000.0
    } else {
        v.to_degrees()
    }
}

/// `shaketable check`: validate the table and report its home pose.
pub fn check(cfg: &TableConfig) -> Result<(), String> {
    let t = &cfg.table;
    let legs = t
        .check_pose(&t.home())
        .map_err(|v| format!("home pose infeasible: {v}"))?;
    let l = legs.lengths();
    println!("table \"{}\": ok", cfg.file.name);
    println!(
        "home lengths S1..T3 [m]: {:.4} {:.4} {:.4} {:.4} {:.4} {:.4}",
        l[0], l[1], l[2], l[3], l[4], l[5]
    );
    println!("home condition number λ = {:.3}", t.condition_number(&legs));
    Ok(())
}

/// `shaketable workspace`: Table 1 beside the paper, optionally JSON and the Fig. 6 CSVs.
pub fn workspace(
    cfg: &TableConfig,
    json: bool,
    maps: Option<&Path>,
    grid: usize,
) -> Result<(), String> {
    let t = &cfg.table;
    let opts = SweepOptions::default();
    let reach = workspace::table1(t, &opts);
    if json {
        let mut obj = serde_json::Map::new();
        for r in &reach {
            obj.insert(
                r.axis.to_string(),
                serde_json::json!({
                    "min": r.min.value,
                    "max": r.max.value,
                    "min_limited_by": r.min.limited_by,
                    "max_limited_by": r.max.limited_by,
                }),
            );
        }
        println!(
            "{}",
            serde_json::to_string_pretty(&obj).map_err(|e| e.to_string())?
        );
    } else {
        println!("Table 1: extreme reach from home, other coordinates at home");
        println!(
            "{:<6} {:>5} {:>10} {:>10}  {:<22} {:>10} {:>10}  {:<22}",
            "axis", "unit", "min", "paper", "min limited by", "max", "paper", "max limited by"
        );
        for (i, r) in reach.iter().enumerate() {
            let u = if i < 3 { "mm" } else { "deg" };
            println!(
                "{:<6} {:>5} {:>10.2} {:>10.2}  {:<22} {:>10.2} {:>10.2}  {:<22}",
                AXES[i],
                u,
                unit(i, r.min.value),
                unit(i, PAPER_TABLE_1[i][0]),
                r.min.limited_by,
                unit(i, r.max.value),
                unit(i, PAPER_TABLE_1[i][1]),
                r.max.limited_by
            );
        }
    }
    let pos = workspace::position_map(t, 0.25, grid);
    let ori = workspace::orientation_map(t, 5f64.to_radians(), grid);
    if !json {
        println!(
            "Fig. 6: λ over x, y ∈ ±250 mm at z = +200 mm: max {:.3} over {} feasible of {} points",
            pos.max_feasible(),
            pos.feasible_count(),
            pos.values.len()
        );
        println!(
            "Fig. 6: λ over roll, pitch ∈ ±5° at yaw = 3°: max {:.3} over {} feasible of {} points",
            ori.max_feasible(),
            ori.feasible_count(),
            ori.values.len()
        );
    }
    if let Some(dir) = maps {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        for (name, m) in [("position_map.csv", &pos), ("orientation_map.csv", &ori)] {
            let p = dir.join(name);
            std::fs::write(&p, m.to_csv()).map_err(|e| format!("{}: {e}", p.display()))?;
            if !json {
                println!("wrote {}", p.display());
            }
        }
    }
    Ok(())
}
