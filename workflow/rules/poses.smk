# Stage 2: camera detections, estimated poses with their quality, and the geographic split
# (DESIGN sections 2-6). Every later rule takes results/split.parquet as an input.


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
        "../../envs/xdmap.yaml"
    threads: 1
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
        "../../envs/xdmap.yaml"
    threads: 1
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
        "../../envs/xdmap.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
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
        "../../envs/xdmap.yaml"
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    script:
        "../scripts/pose_table.py"


rule split:
    input:
        poses=expand("results/{seq}/poses.parquet", seq=config["sequences"]),
    output:
        split="results/split.parquet",
        figure=report(
            "results/figures/split.png",
            caption="../report/split.rst",
            category="Split",
        ),
    log:
        "results/logs/split.log",
    benchmark:
        "results/benchmarks/split.tsv"
    conda:
        "../../envs/xdmap.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    params:
        split=config["split"],
        sequences=list(config["sequences"]),
        cities={seq: spec["city"] for seq, spec in config["sequences"].items()},
    script:
        "../scripts/split.py"
