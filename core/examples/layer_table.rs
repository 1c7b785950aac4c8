//! Prints the layer table of the default config, one JSON object per line:
//! `cargo run -p urs-core --example layer_table`.
use urs_core::network::{for_each_layer, Act};
use urs_core::Config;

fn main() {
    for_each_layer(&Config::DEFAULT, |l| {
        let (shape, n) = l.weight_shape();
        let shape: Vec<String> = shape[..n].iter().map(|v| v.to_string()).collect();
        println!(
            "{{\"name\":\"{}\",\"module\":\"{}\",\"weight\":[{}],\"bias\":[{}],\"kernel\":{},\"stride\":{},\"groups\":{},\"conv3d\":{},\"relu\":{},\"out_scale\":{},\"runs\":{}}}",
            l.name, l.module.name(), shape.join(","), l.c_out, l.kernel, l.stride, l.groups, l.is_3d, l.act == Act::Relu, l.out_scale, l.runs
        );
    });
}
