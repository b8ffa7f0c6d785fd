// Tokenise documents with a TextMate grammar, as VS Code does (vscode-textmate
// and its Oniguruma build).  stdin: {"grammar": path, "docs": {name: text}};
// stdout: {name: [[{"text", "scopes"}, ...] per line]}.  Modules are found
// through NODE_PATH (the project-local editors/node/node_modules).
const fs = require("fs");
const path = require("path");
const vsctm = require("vscode-textmate");
const oniguruma = require("vscode-oniguruma");

const input = JSON.parse(fs.readFileSync(0, "utf8"));
const wasm = fs.readFileSync(path.join(path.dirname(require.resolve("vscode-oniguruma")), "onig.wasm")).buffer;
const onigLib = oniguruma.loadWASM(wasm).then(() => ({
  createOnigScanner: (patterns) => new oniguruma.OnigScanner(patterns),
  createOnigString: (s) => new oniguruma.OnigString(s),
}));
const registry = new vsctm.Registry({
  onigLib,
  loadGrammar: async () => vsctm.parseRawGrammar(fs.readFileSync(input.grammar, "utf8"), input.grammar),
});

registry.loadGrammar("source.matc").then((grammar) => {
  const out = {};
  for (const [name, text] of Object.entries(input.docs)) {
    let stack = vsctm.INITIAL;
    out[name] = text.split("\n").map((line) => {
      const r = grammar.tokenizeLine(line, stack);
      stack = r.ruleStack;
      return r.tokens.map((t) => ({ text: line.slice(t.startIndex, t.endIndex), scopes: t.scopes }));
    });
  }
  process.stdout.write(JSON.stringify(out));
}).catch((e) => { console.error(e); process.exit(1); });
