# Stage 2: camera detections, estimated poses with their quality, and the geographic split
# (architecture sections 2-6): split per sequence from its own poses, checked over all sequences.
# detect and estimate_poses take the drive's check (drive_summary.json) as an input, and every
# later reader of a drive takes their outputs: nothing is made from a drive that failed it.


rule detect:
    input:
        drive="results/drives/{seq}",
        checked="results/{seq}/drive_summary.json",
    output:
        "results/{seq}/detections.parquet",
    log:
        "results/logs/detect/{seq}.log",
    benchmark:
        "results/benchmarks/detect/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("detect"),
        runtime=runtime_of("detect"),
    params:
        detector=config["detector"],
        seed=config["seed"],
    script:
        "../scripts/detect.py"


scattergather:
    odometry=config["poses"]["chunks"],


rule odometry:
    input:
        drive="results/drives/{seq}",
        checked="results/{seq}/drive_summary.json",
    output:
        "results/{seq}/odometry/{scatteritem}.parquet",
    log:
        "results/logs/odometry/{seq}/{scatteritem}.log",
    benchmark:
        "results/benchmarks/odometry/{seq}/{scatteritem}.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("odometry"),
        runtime=runtime_of("odometry"),
    params:
        poses=config["poses"],
    script:
        "../scripts/odometry.py"


rule estimate_poses:
    input:
        drive="results/drives/{seq}",
        checked="results/{seq}/drive_summary.json",
        chunks=gather.odometry("results/{{seq}}/odometry/{scatteritem}.parquet"),
    output:
        "results/{seq}/poses.parquet",
    log:
        "results/logs/estimate_poses/{seq}.log",
    benchmark:
        "results/benchmarks/estimate_poses/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("estimate_poses"),
        runtime=runtime_of("estimate_poses"),
    params:
        poses=config["poses"],
    script:
        "../scripts/estimate_poses.py"


rule pose_quality:
    input:
        drive="results/drives/{seq}",
        poses="results/{seq}/poses.parquet",
    output:
        "results/{seq}/pose_quality.json",
    log:
        "results/logs/pose_quality/{seq}.log",
    benchmark:
        "results/benchmarks/pose_quality/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("pose_quality"),
        runtime=runtime_of("pose_quality"),
    script:
        "../scripts/pose_quality.py"


rule pose_table:
    input:
        quality=expand(
            "results/{seq}/pose_quality.json", seq=targets.simulated_sequences(config)
        ),
    output:
        csv=report(
            "results/tables/pose_quality.csv",
            caption="../report/pose_quality.rst",
            category="Poses",
        ),
        md="results/tables/pose_quality.md",
    log:
        "results/logs/pose_table.log",
    benchmark:
        "results/benchmarks/pose_table.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("pose_table"),
        runtime=runtime_of("pose_table"),
    script:
        "../scripts/pose_table.py"


rule split:
    input:
        poses="results/{seq}/poses.parquet",
    output:
        "results/{seq}/split.parquet",
    log:
        "results/logs/split/{seq}.log",
    benchmark:
        "results/benchmarks/split/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("split"),
        runtime=runtime_of("split"),
    params:
        city=city_name_of,
        test_areas=test_areas_of_sequence,
        buffer_m=config["split"]["buffer_m"],
        eval_every=config["split"]["eval_every"],
    script:
        "../scripts/split.py"


rule split_check:
    input:
        splits=expand("results/{seq}/split.parquet", seq=config["sequences"]),
        poses=expand("results/{seq}/poses.parquet", seq=config["sequences"]),
        maps=expand("results/{seq}/map.parquet", seq=config["sequences"]),
        drives=expand("results/drives/{seq}", seq=config["sequences"]),
    output:
        check="results/split_check.json",
        csv=report(
            "results/tables/split.csv",
            caption="../report/split_table.rst",
            category="Split",
        ),
        md="results/tables/split.md",
        figure=report(
            "results/figures/split.png",
            caption="../report/split.rst",
            category="Split",
        ),
    log:
        "results/logs/split_check.log",
    benchmark:
        "results/benchmarks/split_check.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("split_check"),
        runtime=runtime_of("split_check"),
    params:
        test_areas=config["split"]["test_areas"],
        buffer_m=config["split"]["buffer_m"],
        object_leak=config["split"]["object_leak"],
        object_match_m=config["split"]["object_match_m"],
        variants=config["labels"]["variants"],
        frame_rate_hz=config["sensors"]["frame_rate_hz"],
    script:
        "../scripts/split_check.py"
