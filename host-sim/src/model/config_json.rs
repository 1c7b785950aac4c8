//! `Config` ⇄ JSON, with the Rust field names (the safetensors `urs_config` metadata).

use serde_json::{json, Map, Value};
use urs_core::{Config, StageConfig};

pub fn config_to_json(c: &Config) -> Value {
    let stages: Vec<Value> = c
        .stages
        .iter()
        .map(|s| {
            json!({
                "trunk": s.trunk, "feat": s.feat, "groups": s.groups, "hidden": s.hidden,
                "motion": s.motion, "motion_kernel": s.motion_kernel, "iters": s.iters,
                "separable": s.separable, "lookup_radius": s.lookup_radius, "radius": s.radius,
                "delta": s.delta, "offset_max": s.offset_max,
            })
        })
        .collect();
    json!({
        "c_in": c.c_in, "dmax": c.dmax, "stem": c.stem, "stages": stages, "reg3d": c.reg3d,
        "head": c.head, "unc": c.unc, "mono": c.mono, "mutual": c.mutual,
        "mutual_iters": c.mutual_iters, "conf_threshold": c.conf_threshold, "dem": c.dem,
    })
}

fn field<'a>(m: &'a Map<String, Value>, k: &str) -> Result<&'a Value, String> {
    m.get(k).ok_or_else(|| format!("config JSON lacks field `{k}`"))
}

fn uint<T: TryFrom<u64>>(m: &Map<String, Value>, k: &str) -> Result<T, String> {
    let v = field(m, k)?.as_u64().ok_or_else(|| format!("config field `{k}` is not a non-negative integer"))?;
    T::try_from(v).map_err(|_| format!("config field `{k}` = {v} is out of range"))
}

fn float(m: &Map<String, Value>, k: &str) -> Result<f32, String> {
    field(m, k)?.as_f64().map(|v| v as f32).ok_or_else(|| format!("config field `{k}` is not a number"))
}

fn boolean(m: &Map<String, Value>, k: &str) -> Result<bool, String> {
    field(m, k)?.as_bool().ok_or_else(|| format!("config field `{k}` is not a boolean"))
}

/// Parses and validates a config; the error is a one-line message.
pub fn config_from_json(v: &Value) -> Result<Config, String> {
    let m = v.as_object().ok_or("config JSON is not an object")?;
    let stages_v = field(m, "stages")?.as_array().ok_or("config field `stages` is not an array")?;
    if stages_v.len() != 3 {
        return Err(format!("config has {} stages, expected 3 (1/16, 1/8, 1/4)", stages_v.len()));
    }
    let mut stages = [Config::DEFAULT.stages[0]; 3];
    for (i, s) in stages_v.iter().enumerate() {
        let s = s.as_object().ok_or("a config stage is not an object")?;
        stages[i] = StageConfig {
            trunk: uint(s, "trunk")?,
            feat: uint(s, "feat")?,
            groups: uint(s, "groups")?,
            hidden: uint(s, "hidden")?,
            motion: uint(s, "motion")?,
            motion_kernel: uint(s, "motion_kernel")?,
            iters: uint(s, "iters")?,
            separable: boolean(s, "separable")?,
            lookup_radius: uint(s, "lookup_radius")?,
            radius: uint(s, "radius")?,
            delta: float(s, "delta")?,
            offset_max: float(s, "offset_max")?,
        };
    }
    let mono_v = field(m, "mono")?.as_array().ok_or("config field `mono` is not an array")?;
    if mono_v.len() != 3 {
        return Err("config field `mono` must have 3 widths".into());
    }
    let mut mono = [0u16; 3];
    for (i, v) in mono_v.iter().enumerate() {
        mono[i] = v.as_u64().and_then(|v| u16::try_from(v).ok()).ok_or("config field `mono` holds a bad width")?;
    }
    let c = Config {
        c_in: uint(m, "c_in")?,
        dmax: uint(m, "dmax")?,
        stem: uint(m, "stem")?,
        stages,
        reg3d: uint(m, "reg3d")?,
        head: uint(m, "head")?,
        unc: uint(m, "unc")?,
        mono,
        mutual: uint(m, "mutual")?,
        mutual_iters: uint(m, "mutual_iters")?,
        conf_threshold: float(m, "conf_threshold")?,
        dem: uint(m, "dem")?,
    };
    c.validate().map_err(|e| format!("invalid config: {e}"))?;
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_config_round_trips() {
        let j = config_to_json(&Config::DEFAULT);
        assert_eq!(config_from_json(&j).unwrap(), Config::DEFAULT);
    }

    #[test]
    fn bad_configs_give_messages() {
        let mut j = config_to_json(&Config::DEFAULT);
        j["dmax"] = json!(100);
        assert!(config_from_json(&j).unwrap_err().contains("dmax"));
        let mut j = config_to_json(&Config::DEFAULT);
        j.as_object_mut().unwrap().remove("stem");
        assert!(config_from_json(&j).unwrap_err().contains("stem"));
        let mut j = config_to_json(&Config::DEFAULT);
        j["stages"][1]["iters"] = json!(-1);
        assert!(config_from_json(&j).is_err());
    }
}
