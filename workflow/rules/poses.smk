# Stage 2: camera detections, estimated poses with their quality, and the geographic split
# (DESIGN sections 2-6): split per sequence from its own poses, checked over all sequences.


rule detect:
    input:
        drive="results/drives/{seq}",
    output:
        "results/{seq}/detections.parquet",
    log:
        "results/logs/detect/{seq}.log",
    benchmark:
        "results/benchmarks/detect/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=4000,
        runtime=120,
    params:
        detector=config["detector"],
        seed=config["seed"],
    script:
        "../scripts/detect.py"


rule estimate_poses:
    input:
        drive="results/drives/{seq}",
    output:
        "results/{seq}/poses.parquet",
    log:
        "results/logs/estimate_poses/{seq}.log",
    benchmark:
        "results/benchmarks/estimate_poses/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=4000,
        runtime=120,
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
    script:
        "../scripts/pose_quality.py"


rule pose_table:
    input:
        quality=expand("results/{seq}/pose_quality.json", seq=config["sequences"]),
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
    output:
        check="results/split_check.json",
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
    params:
        test_areas=config["split"]["test_areas"],
        buffer_m=config["split"]["buffer_m"],
    script:
        "../scripts/split_check.py"
