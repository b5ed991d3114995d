use coseg_geometry::{Shape, sample_shape};
use criterion::{Criterion, criterion_group, criterion_main};

fn sampling(c: &mut Criterion) {
    let shape = Shape::Mesh(coseg_bench::sphere_mesh(30_000));
    let mut group = c.benchmark_group("sample");
    group.sample_size(20);
    group.bench_function("2048 points from a 30k-face mesh", |b| b.iter(|| sample_shape(&shape, 2048, 7)));
    group.finish();
}

criterion_group!(benches, sampling);
criterion_main!(benches);
