"""Sphinx configuration of the course site (`make site`): the committed, executed notebooks as pages, with
the README as the front page. Nothing is executed at build time. With COURSE_SITE=student (`make student-site`) it
builds the student's site instead: the student copies under their own front page (docs/student/index.md)."""

import os

STUDENT = os.environ.get("COURSE_SITE") == "student"

project = "Exploration by disagreement: a course"
author = "the disagreement-exploration developers"
extensions = ["myst_nb", "sphinx-mathjax-offline"]  # MathJax from the site itself, not a CDN
root_doc = "index" if STUDENT else "docs/index"
exclude_patterns = [
    ".venv",
    "build",
    "data",
    "tests",
    "minilib",
    "benchmarks",
    ".ci",
    "**/.ipynb_checkpoints",
    ".pytest_cache",
    "*.egg-info",
    "MUJOCO_LOG.TXT",
]
include_patterns = [*(["index.md", "docs/background.md"] if STUDENT else ["docs/*.md"]), "notebooks/*.ipynb"]
nb_execution_mode = "off"  # the notebooks are committed executed at the course budget
myst_enable_extensions = ["dollarmath", "amsmath", "html_image"]
myst_heading_anchors = 3
html_theme = "sphinx_book_theme"
html_title = "Exploration by disagreement"
# the results page is one wide table: no contents column beside it
html_theme_options = {"show_toc_level": 2, "secondary_sidebar_items": {"**": ["page-toc"], "docs/results": []}}
html_extra_path = [] if STUDENT else ["root"]  # build/site/index.html: a pointer to the front page, docs/index.html
