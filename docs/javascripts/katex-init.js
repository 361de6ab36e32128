// Render the maths that pymdownx.arithmatex (generic mode) leaves as \( \) and \[ \] inside
// .arithmatex elements, with the local KaTeX copy (tools/mkdocs_katex.py); runs again after
// each instant-navigation page change (Material's document$).
(function () {
  function render(root) {
    root.querySelectorAll(".arithmatex").forEach(function (el) {
      renderMathInElement(el, {
        delimiters: [
          { left: "\\(", right: "\\)", display: false },
          { left: "\\[", right: "\\]", display: true },
        ],
        throwOnError: false,
      });
    });
  }
  if (typeof document$ !== "undefined") {
    document$.subscribe(function (doc) { render(doc.body || document.body); });
  } else {
    document.addEventListener("DOMContentLoaded", function () { render(document.body); });
  }
})();
