# Stage 6: the frame browser of every sequence (xdmap.browser): a page that opens offline from
# the report, with the range image's layers, a bird's-eye view and each frame's label IoU.


rule frame_browser:
    input:
        unpack(browser_inputs),
    output:
        report(
            directory("results/browser/{seq}"),
            htmlindex="index.html",
            caption="../report/frame_browser.rst",
            category="Frame browser",
        ),
    log:
        "results/logs/frame_browser/{seq}.log",
    benchmark:
        "results/benchmarks/frame_browser/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("frame_browser"),
        runtime=runtime_of("frame_browser"),
    params:
        browser=config["browser"],
        test_areas=test_areas_of_sequence,
    script:
        "../scripts/frame_browser.py"
