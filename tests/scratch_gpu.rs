mod common;
#[test]
fn scratch() {
    let Some(gpu) = common::gpu() else { return };
    let mesh = tbn::generate::mirrored_torus(64, 32);
    let cpu = tbn::lengyel::compute(&mesh, "torus").unwrap();
    for o in [
        Default::default(),
        tbn::gpu::LimitOverrides {
            max_storage_buffer_range: Some(40000),
            max_work_group_count: Some(5),
            force_staging: true,
        },
    ] {
        let (g, t) = gpu.compute(&mesh, "torus", &o).unwrap();
        eprintln!("{:?} {:?}", gpu.info().name, t);
        assert_eq!(cpu, g);
    }
    common::assert_no_validation_messages(&gpu);
}
