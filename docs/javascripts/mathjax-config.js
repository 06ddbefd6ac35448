// MathJax 3 for pymdownx.arithmatex (generic mode): typeset the spans and divs it marks, number the
// equations by their \tag{} (the paper's numbers). MathJax itself is assets/mathjax/tex-svg.js, copied
// into the site from the package django-static-mathjax (scripts/mkdocs_hooks.py): nothing is fetched.
window.MathJax = {
  tex: {
    inlineMath: [["\\(", "\\)"]],
    displayMath: [["\\[", "\\]"]],
    processEscapes: true,
    processEnvironments: true,
    tags: "ams"
  },
  options: {
    ignoreHtmlClass: ".*|",
    processHtmlClass: "arithmatex"
  },
  svg: { fontCache: "global" }
};
if (typeof document$ !== "undefined") {
  document$.subscribe(function () {
    if (window.MathJax && MathJax.typesetPromise) {
      MathJax.startup.output.clearCache();
      MathJax.typesetClear();
      MathJax.texReset();
      MathJax.typesetPromise();
    }
  });
}
