// Starts `matc lsp` for .mat files (and .vml files, for their diagnostics).
const vscode = require("vscode");
const { LanguageClient } = require("vscode-languageclient/node");

let client;

function activate(context) {
  const config = vscode.workspace.getConfiguration("matc");
  const [command, ...args] = config.get("server.command");
  const documentSelector = [{ language: "matc" }];
  if (config.get("lintVml")) {
    documentSelector.push({ scheme: "file", pattern: "**/*.vml" });
  }
  client = new LanguageClient("matc", "matc lsp", { command, args }, { documentSelector });
  context.subscriptions.push(client);
  return client.start();
}

function deactivate() {
  return client ? client.stop() : undefined;
}

module.exports = { activate, deactivate };
